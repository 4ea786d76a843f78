//! A synthetic linear dynamical system rendered as images: fit PCA, train the dynamics and a
//! binary head until they overfit the tiny dataset, save the model, and check that the same
//! seed gives the same file bytes.

use evwm_learn::dynamics::{Dynamics, DynamicsConfig, DynamicsTrainer, RolloutWorkspace, Windows};
use evwm_learn::encoder::{Encoder, LinearEncoder, PcaConfig};
use evwm_learn::heads::{Channel, EventHead, EventHeadConfig, EventHeadTrainer, InputBlock};
use evwm_learn::model::WorldModel;
use evwm_learn::nn::{Activation, AdamWConfig, Matrix};
use evwm_learn::rng::Rng;
use evwm_learn::store::ModelErrorKind;

const SIDE: usize = 12;
const FRAMES: usize = 16;
const EPISODES: usize = 6;
const K: usize = 2;
const H: usize = 2;

/// x_{t+1} = A x_t + B a_t, A a slightly damped rotation.
fn step(x: [f32; 2], a: [f32; 2]) -> [f32; 2] {
    let (c, s) = (0.98 * 0.2f32.cos(), 0.98 * 0.2f32.sin());
    [
        c * x[0] - s * x[1] + 0.15 * a[0],
        s * x[0] + c * x[1] + 0.15 * a[1],
    ]
}

/// A Gaussian blob at the state's position on a 12×12 grey image.
fn render(x: [f32; 2]) -> Vec<u8> {
    let (cx, cy) = (5.5 + 3.5 * x[0], 5.5 + 3.5 * x[1]);
    (0..SIDE * SIDE)
        .map(|p| {
            let (px, py) = ((p % SIDE) as f32, (p / SIDE) as f32);
            let d2 = (px - cx).powi(2) + (py - cy).powi(2);
            (255.0 * (-d2 / 8.0).exp()).round() as u8
        })
        .collect()
}

struct Episode {
    states: Vec<[f32; 2]>,
    images: Vec<u8>,
    actions: Vec<f32>,
}

fn dataset(seed: u64) -> Vec<Episode> {
    let mut rng = Rng::new(seed);
    (0..EPISODES)
        .map(|_| {
            let mut x = [rng.uniform(-0.8, 0.8), rng.uniform(-0.8, 0.8)];
            let mut ep = Episode {
                states: vec![],
                images: vec![],
                actions: vec![],
            };
            for t in 0..FRAMES {
                ep.states.push(x);
                ep.images.extend(render(x));
                if t + 1 < FRAMES {
                    let a = [rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)];
                    ep.actions.extend(a);
                    x = step(x, a);
                }
            }
            ep
        })
        .collect()
}

struct Trained {
    model: WorldModel,
    dyn_losses: (f32, f32),
    head_losses: (f32, f32),
    head_accuracy: f32,
    rollout_error: (f32, f32),
}

fn train(seed: u64) -> Trained {
    let data = dataset(1);
    let all_images: Vec<u8> = data.iter().flat_map(|e| e.images.clone()).collect();
    let n_frames = EPISODES * FRAMES;
    let pixels: Vec<f32> = all_images.iter().map(|&p| p as f32 / 255.0).collect();
    let pca = PcaConfig {
        dim: 8,
        oversample: 6,
        power_iterations: 2,
        whiten: true,
        max_samples: 64,
        seed,
    };
    let encoder = LinearEncoder::fit_pca(&pixels, n_frames, SIDE * SIDE, &pca).unwrap();
    let d = encoder.dim();

    // windows of encoded frames, and the head's data (label: x₀ > 0 at the window's end)
    let mut windows = Windows::empty(K, H, d, 2);
    let mut head_in = Vec::new();
    let mut labels = Vec::new();
    for ep in &data {
        let z = encoder.encode_batch_u8(&ep.images, FRAMES);
        windows.push_episode(&z, &ep.actions);
        for start in 0..=(FRAMES - K - H) {
            let (now, end) = (start + K - 1, start + K + H - 1);
            head_in.extend_from_slice(&z[end * d..(end + 1) * d]);
            head_in.extend_from_slice(&z[now * d..(now + 1) * d]);
            labels.push((ep.states[end][0] > 0.0) as u32 as f32);
        }
    }
    let cfg = DynamicsConfig {
        latent_dim: d,
        proprio_dim: 0,
        action_dim: 2,
        frameskip: 1,
        history: K,
        hidden: vec![64, 64],
        activation: Activation::Gelu,
        layer_norm: false,
    };
    let mut dynamics = Dynamics::new(cfg, seed);
    dynamics.fit_statistics(&windows);
    let mut tr = DynamicsTrainer::new(
        &dynamics,
        AdamWConfig {
            lr: 3e-3,
            weight_decay: 0.0,
            ..Default::default()
        },
        0.5,
    );
    let mut order: Vec<usize> = (0..windows.len()).collect();
    let mut rng = Rng::new(seed);
    let first = tr.step(&mut dynamics, &windows).total;
    for _ in 0..150 {
        rng.shuffle(&mut order);
        for chunk in order.chunks(32) {
            tr.step(&mut dynamics, &windows.select(chunk));
        }
    }
    let mut scratch = dynamics.mlp.zeros_like();
    let last = dynamics.loss_and_grad(&windows, 0.5, &mut scratch).total;

    // rollout error against copying the last frame, on the training windows
    let mut ws = RolloutWorkspace::default();
    let (mut err, mut copy) = (0f64, 0f64);
    for i in 0..windows.len() {
        let row = windows.states.row(i);
        let pred = dynamics.rollout(&row[..K * d], windows.actions.row(i), 1, H, &mut ws);
        let truth = &row[(K + H - 1) * d..];
        let last_seen = &row[(K - 1) * d..K * d];
        for c in 0..d {
            err += ((pred[(H - 1) * d + c] - truth[c]) as f64).powi(2);
            copy += ((last_seen[c] - truth[c]) as f64).powi(2);
        }
    }

    let n = labels.len();
    let x = Matrix::from_vec(n, 2 * d, head_in);
    let t = Matrix::from_vec(n, 1, labels);
    let mask = Matrix::from_fn(n, 1, |_, _| 1.0);
    let hcfg = EventHeadConfig {
        channels: vec![Channel::binary("right_half")],
        inputs: vec![
            InputBlock::new("terminal", d),
            InputBlock::new("current", d),
        ],
        hidden: vec![32],
        activation: Activation::Silu,
        layer_norm: false,
        ensemble: 2,
        smooth_l1_beta: 1.0,
    };
    let mut heads = EventHead::new(hcfg, seed);
    heads.fit_statistics(&x, &t, &mask);
    let mut htr = EventHeadTrainer::new(
        &heads,
        AdamWConfig {
            lr: 1e-2,
            weight_decay: 0.0,
            ..Default::default()
        },
    );
    let h_first = htr.step(&mut heads, &x, &t, &mask);
    let mut h_last = h_first;
    for _ in 0..400 {
        h_last = htr.step(&mut heads, &x, &t, &mask);
    }
    let p = heads.predict(&x);
    let acc = (0..n)
        .filter(|&i| (p.values.get(i, 0) > 0.5) == (t.get(i, 0) > 0.5))
        .count() as f32
        / n as f32;

    let info = serde_json::json!({"problem": "synthetic_lds", "seed": seed});
    Trained {
        model: WorldModel {
            info,
            encoder,
            dynamics,
            heads,
            ranked: None,
        },
        dyn_losses: (first, last),
        head_losses: (h_first, h_last),
        head_accuracy: acc,
        rollout_error: (err as f32, copy as f32),
    }
}

#[test]
fn overfits_a_tiny_dataset_and_is_deterministic() {
    let a = train(42);
    println!(
        "dynamics loss {:?}, head loss {:?}, head accuracy {}, H-step rollout SSE vs copy-last {:?}",
        a.dyn_losses, a.head_losses, a.head_accuracy, a.rollout_error
    );
    if let Ok(path) = std::env::var("EVWM_LEARN_WRITE_MODEL") {
        a.model.save(std::path::Path::new(&path)).unwrap();
    }
    let (f, l) = a.dyn_losses;
    assert!(l < f / 10.0, "dynamics loss {f} -> {l}");
    let (hf, hl) = a.head_losses;
    assert!(hl < hf / 10.0, "head loss {hf} -> {hl}");
    assert!(a.head_accuracy == 1.0, "head accuracy {}", a.head_accuracy);
    let (e, c) = a.rollout_error;
    assert!(e < c / 5.0, "rollout error {e} vs copy-last-frame {c}");

    let dir = std::env::temp_dir().join(format!("evwm-learn-e2e-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (pa, pb) = (dir.join("a.safetensors"), dir.join("b.safetensors"));
    a.model.save(&pa).unwrap();
    train(42).model.save(&pb).unwrap();
    let (ba, bb) = (std::fs::read(&pa).unwrap(), std::fs::read(&pb).unwrap());
    assert!(ba == bb, "same seed, different model bytes");

    let back = WorldModel::load(&pa).unwrap();
    assert_eq!(back, a.model);

    // another seed gives another model
    let pc = dir.join("c.safetensors");
    train(43).model.save(&pc).unwrap();
    assert_ne!(std::fs::read(&pc).unwrap(), ba);

    // a truncated copy is refused with the file's name
    let pt = dir.join("t.safetensors");
    std::fs::write(&pt, &ba[..ba.len() / 2]).unwrap();
    let e = WorldModel::load(&pt).unwrap_err();
    assert!(matches!(e.kind, ModelErrorKind::Truncated { .. }));
    assert!(e.to_string().contains("t.safetensors"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
