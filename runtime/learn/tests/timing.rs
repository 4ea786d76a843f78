//! Timings, not tests: run with
//! `cargo test -p evwm-learn --release --test timing -- --ignored --nocapture`
//! (numbers in runtime/learn/README.md). Each prints the median of several runs.

use evwm_learn::dynamics::{Dynamics, DynamicsConfig, DynamicsTrainer, RolloutWorkspace, Windows};
use evwm_learn::nn::{
    self, mse, Activation, AdamW, AdamWConfig, Matrix, Mlp, MlpCache, MlpConfig, Params,
};
use evwm_learn::rng::Rng;
use std::time::Instant;

fn median_ms(reps: usize, mut f: impl FnMut()) -> f64 {
    f(); // warm up
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(|a, b| a.partial_cmp(b).unwrap());
    t[reps / 2]
}

fn dyn_config() -> DynamicsConfig {
    DynamicsConfig {
        latent_dim: 64,
        proprio_dim: 0,
        action_dim: 10,
        frameskip: 5,
        history: 3,
        hidden: vec![256, 256],
        activation: Activation::Gelu,
        layer_norm: false,
    }
}

#[test]
#[ignore]
fn time_rollout_300x5() {
    let m = Dynamics::new(dyn_config(), 1);
    let mut rng = Rng::new(2);
    let mut hist = vec![0f32; 3 * 64];
    rng.fill_normal(&mut hist, 1.0);
    let mut acts = vec![0f32; 300 * 5 * 10];
    rng.fill_normal(&mut acts, 1.0);
    let mut ws = RolloutWorkspace::default();
    for threads in [1, 2] {
        nn::set_threads(threads);
        let ms = median_ms(51, || {
            std::hint::black_box(m.rollout(&hist, &acts, 300, 5, &mut ws));
        });
        println!("rollout 300 candidates x 5 steps (d=64, k=3, a=10, hidden 256x2, GELU), {threads} thread(s): {ms:.2} ms");
    }
}

#[test]
#[ignore]
fn time_mlp_training_step() {
    let mut rng = Rng::new(3);
    for (input, label) in [
        (202, "202-256-256-64 (dynamics: k=3, d=64, a=10)"),
        (128, "128-256-256-64 (DESIGN.md's)"),
    ] {
        for threads in [1, 2] {
            nn::set_threads(threads);
            for batch in [32, 64, 128, 256] {
                let cfg = MlpConfig {
                    input,
                    hidden: vec![256, 256],
                    output: 64,
                    activation: Activation::Gelu,
                    layer_norm: false,
                };
                let mut mlp = Mlp::new(cfg, &mut rng);
                let mut grads = mlp.zeros_like();
                let mut opt = AdamW::new(AdamWConfig::default());
                let mut x = Matrix::zeros(batch, input);
                rng.fill_normal(x.data_mut(), 1.0);
                let mut y = Matrix::zeros(batch, 64);
                rng.fill_normal(y.data_mut(), 1.0);
                let mut cache = MlpCache::default();
                let ms = median_ms(31, || {
                    grads.zero();
                    let out = mlp.forward_train(&x, &mut cache);
                    let l = mse(out, &y, None);
                    mlp.backward(&cache, &l.grad, &mut grads, None);
                    opt.step(&mut mlp, &grads);
                });
                println!("MLP {label}, batch {batch}, {threads} thread(s): {ms:.2} ms per training step (forward, MSE, backward, AdamW)");
            }
        }
    }
    nn::set_threads(0);
}

#[test]
#[ignore]
fn time_dynamics_step_with_rollout_loss() {
    let cfg = dyn_config();
    let mut m = Dynamics::new(cfg, 1);
    let mut rng = Rng::new(4);
    let mut w = Windows::empty(3, 3, 64, 10);
    for _ in 0..8 {
        let mut st = vec![0f32; 40 * 64];
        let mut ac = vec![0f32; 39 * 10];
        rng.fill_normal(&mut st, 1.0);
        rng.fill_normal(&mut ac, 1.0);
        w.push_episode(&st, &ac);
    }
    m.fit_statistics(&w);
    for rollout_weight in [0.0, 1.0] {
        let mut tr = DynamicsTrainer::new(&m, AdamWConfig::default(), rollout_weight);
        let idx: Vec<usize> = (0..64).collect();
        let batch = w.select(&idx);
        let ms = median_ms(21, || {
            tr.step(&mut m, &batch);
        });
        println!(
            "dynamics step, 64 windows x 3 steps, rollout weight {rollout_weight}: {ms:.2} ms"
        );
    }
}

#[test]
#[ignore]
fn time_parts() {
    let mut rng = Rng::new(3);
    nn::set_threads(1);
    let mut x = Matrix::zeros(256, 256);
    rng.fill_normal(x.data_mut(), 1.0);
    let mut w = Matrix::zeros(256, 256);
    rng.fill_normal(w.data_mut(), 1.0);
    let mut out = Matrix::default();
    let ms = median_ms(51, || nn::matmul_xwt(&mut out, &x, &w));
    println!(
        "gemm 256x256x256 (x·wᵀ, row-major): {ms:.3} ms = {:.1} GFLOP/s",
        2.0 * 256f64.powi(3) / ms / 1e6
    );
    let mut g = Matrix::zeros(256, 256);
    let ms = median_ms(51, || {
        nn::gemm(g.as_faer_mut(), true, x.as_faer().transpose(), w.as_faer())
    });
    println!("gemm 256x256x256 (xᵀ·w, accumulate): {ms:.3} ms");
    for act in [
        Activation::Relu,
        Activation::Gelu,
        Activation::Silu,
        Activation::Tanh,
    ] {
        let ms = median_ms(51, || {
            std::hint::black_box(act.forward(&x));
        });
        println!("{act:?} forward on 256x256: {ms:.3} ms");
    }
    nn::set_threads(0);
}
