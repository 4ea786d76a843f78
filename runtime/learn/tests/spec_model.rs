//! The spec-bound world model end to end on tiny PointMaze datasets: collect (format
//! evwm.dataset/2), train, overfit, save, reload, refuse what does not fit, retrain the heads
//! for another spec, evaluate.

use evwm_learn::data::TaskBinding;
use evwm_learn::dynamics::RolloutWorkspace;
use evwm_learn::encoder::Encoder;
use evwm_learn::eval::{evaluate, rollout_svg, EvalOptions};
use evwm_learn::spec_model::SpecModel;
use evwm_learn::train::{train, train_heads_only, TrainConfig};
use evwm_sim::dataset::{collect, Collect};
use evwm_sim::policy::PolicyKind;
use std::path::Path;

const POINTMAZE: &str = include_str!("../../../specs/navigation/pointmaze_umaze.bddl");
const WALL: &str = include_str!("../../../specs/navigation/wall_single.bddl");

fn binding(text: &str) -> TaskBinding {
    let (domains, _) = evwm_stdlib::domain_set();
    TaskBinding::from_spec(text, &domains, evwm_verify::Profile::Libero).unwrap()
}

/// The same scene with another goal: another event schema.
fn corridor_spec() -> String {
    POINTMAZE
        .replace("(problem pointmaze_umaze)", "(problem pointmaze_corridor)")
        .replace(
            "(:goal\n    (at point_mass_1 goal_1))",
            "(:goal\n    (in point_mass_1 maze_1_left_corridor))",
        )
}

fn write_dataset(dir: &Path, text: &str, episodes: usize, steps: usize, seed: u64) {
    let b = binding(text);
    let task = evwm_sim::TaskSpec::from_graph(b.verifier.graph(), evwm_sim::EnvOptions::default())
        .unwrap();
    let c = Collect {
        episodes,
        steps,
        seed,
        policy: PolicyKind::Random,
        images: true,
        keep_images: true,
        jobs: 2,
    };
    let make = || task.build();
    let d = collect(&make, &c, false, &|_, _| {});
    d.write(dir, "random", false).unwrap();
}

fn tiny_config() -> TrainConfig {
    TrainConfig {
        latent_dim: 8,
        encoder_samples: 256,
        hidden: vec![48],
        head_hidden: vec![48],
        state_hidden: vec![32],
        rollout_horizon: 2,
        hmax: 2,
        epochs: 40,
        head_epochs: 60,
        batch: 32,
        head_batch: 64,
        lr: 3e-3,
        head_lr: 3e-3,
        threads: 1,
        ..TrainConfig::default()
    }
}

#[test]
fn train_overfit_reload_refuse_retrain_evaluate() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("train");
    write_dataset(&data, POINTMAZE, 6, 40, 100);
    let cfg = tiny_config();

    // same seed, same file
    let (m, report) = train(binding(POINTMAZE), &data, &cfg, 7, &mut |_| {}).unwrap();
    let (m2, _) = train(binding(POINTMAZE), &data, &cfg, 7, &mut |_| {}).unwrap();
    assert!(
        m.to_param_set().to_bytes() == m2.to_param_set().to_bytes(),
        "same seed, different model"
    );
    // it overfits the tiny set
    assert!(
        report.dynamics_loss.1 < 0.5 * report.dynamics_loss.0,
        "{report:?}"
    );
    assert!(report.head_loss.1 < 0.5 * report.head_loss.0, "{report:?}");
    let path = dir.path().join("m.safetensors");
    m.save(&path).unwrap();
    let loaded = SpecModel::load(&path).unwrap();
    assert!(
        loaded.to_param_set().to_bytes() == m.to_param_set().to_bytes(),
        "round trip changed the model"
    );
    assert!(loaded.heads_valid);
    assert_eq!(loaded.meta.problem, "pointmaze_umaze");
    let report = evaluate(
        &loaded,
        &data,
        EvalOptions {
            horizon: 1,
            curve_horizon: 3,
            contrast: 0,
            contrast_cem: 0,
        },
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(report["schema"], "evwm.model-eval/1");
    let auc = report["channels"]["success"]["auc"].as_f64().unwrap();
    assert!(auc > 0.9, "training-set success AUC {auc}");
    assert!(report["channels"]["dist(point_mass_1, goal_1)"]["mae"]
        .as_f64()
        .is_some());
    assert!(rollout_svg(&report, "t").unwrap().starts_with("<svg"));

    // the planner's path: encode, roll out B candidates, predict events, score them
    let reader = evwm_sim::dataset::read::DatasetReader::open(&data).unwrap();
    let ep = reader.episode(0).unwrap();
    let (k, fs) = (loaded.history(), loaded.frameskip());
    let idx: Vec<usize> = (0..k).map(|j| j * fs).collect();
    let img_len = reader.meta().views[0].image_len();
    let imgs: Vec<u8> = idx
        .iter()
        .flat_map(|&f| ep.images[f * img_len..(f + 1) * img_len].to_vec())
        .collect();
    let hist = loaded.encode(&imgs, &[], k);
    let (b, h) = (5, 2);
    let acts = vec![0.3f32; b * h * loaded.action_dim()];
    let preds = loaded.rollout(&hist, &acts, b, h, &mut RolloutWorkspace::default());
    let now = &hist[(k - 1) * loaded.state_dim()..];
    let goal = loaded.goal_from_frame(&ep.frames[0]);
    let ev = loaded
        .predict_events(now, &preds, &acts, b, h, h, &goal)
        .unwrap();
    assert_eq!(ev.lanes, b);
    assert_eq!(ev.channels, loaded.binding.verifier.schema().len());
    let scores = loaded.score_events(&ev);
    assert!(scores.iter().all(|s| s.total.is_finite()));
    let states = loaded.decode_states(&preds[..loaded.state_dim()], 1, &goal);
    let s0 = loaded.decode_states(now, 1, &goal);
    let labels = loaded.binding.verifier.labels(&s0[0], &states[0]);
    assert!(labels.iter().any(|v| v.is_finite()));

    // another scene is refused, naming both
    let e = SpecModel::load_for(&path, binding(WALL), true).unwrap_err();
    assert!(
        e.message.contains("scene") && e.message.contains("pointmaze"),
        "{e}"
    );
    // another schema: refused, unless the state head is accepted
    let corridor = corridor_spec();
    let e = SpecModel::load_for(&path, binding(&corridor), false).unwrap_err();
    assert!(e.message.contains("event schema"), "{e}");
    let sh = SpecModel::load_for(&path, binding(&corridor), true).unwrap();
    assert!(!sh.heads_valid);
    assert!(sh
        .predict_events(now, &preds, &acts, b, h, h, &goal)
        .is_err());
    let r = evaluate(
        &sh,
        &data,
        EvalOptions {
            horizon: 1,
            curve_horizon: 2,
            contrast: 0,
            contrast_cem: 0,
        },
        &mut |_| {},
    )
    .unwrap();
    assert!(r["state_head"]["channels"]["success"]["accuracy"]
        .as_f64()
        .is_some());
    // --heads-only retrains the heads for the new schema
    let (re, _) = train_heads_only(sh, binding(&corridor), &data, &cfg, 7, &mut |_| {}).unwrap();
    let p2 = dir.path().join("corridor.safetensors");
    re.save(&p2).unwrap();
    let again = SpecModel::load(&p2).unwrap();
    assert!(again.heads_valid);
    assert_eq!(again.meta.problem, "pointmaze_corridor");
    assert_eq!(again.model.dynamics, loaded.model.dynamics);

    // bad model files name the file
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.safetensors");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = SpecModel::load(&cut).unwrap_err();
    assert!(e.to_string().contains("cut.safetensors"), "{e}");
    let mut set = loaded.to_param_set();
    let name = set
        .tensors
        .keys()
        .find(|k| k.starts_with("dynamics.mlp"))
        .unwrap()
        .clone();
    set.tensors.get_mut(&name).unwrap().data[0] = f32::NAN;
    let nan = dir.path().join("nan.safetensors");
    set.save(&nan).unwrap();
    let e = SpecModel::load(&nan).unwrap_err();
    assert!(e.to_string().contains("nan.safetensors"), "{e}");

    // bad datasets name the file
    let obs = data.join("obs.u8");
    let len = std::fs::metadata(&obs).unwrap().len();
    std::fs::OpenOptions::new()
        .write(true)
        .open(&obs)
        .unwrap()
        .set_len(len - 10)
        .unwrap();
    let e = evaluate(
        &loaded,
        &data,
        EvalOptions {
            horizon: 1,
            curve_horizon: 2,
            contrast: 0,
            contrast_cem: 0,
        },
        &mut |_| {},
    )
    .unwrap_err();
    assert!(e.0.contains("obs.u8") && e.0.contains("truncated"), "{e}");
    let wall = dir.path().join("wall");
    write_dataset(&wall, WALL, 1, 12, 0);
    let e = evaluate(
        &loaded,
        &wall,
        EvalOptions {
            horizon: 1,
            curve_horizon: 2,
            contrast: 0,
            contrast_cem: 0,
        },
        &mut |_| {},
    )
    .unwrap_err();
    assert!(e.0.contains("dataset.json") && e.0.contains("scene"), "{e}");
}

/// `ranked_steps`: the ranked success scorer is trained, saved with the model, ranks the
/// training windows' successes above their failures, and the evaluation reports it beside the
/// verifier's S; `contrast` scores the recorded windows against Gaussian, zero and shuffled
/// actions from the same starts.
#[test]
fn the_ranked_scorer_and_the_contrast_report() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("train");
    write_dataset(&data, POINTMAZE, 6, 40, 300);
    let plain = tiny_config();
    let (m0, _) = train(binding(POINTMAZE), &data, &plain, 3, &mut |_| {}).unwrap();
    assert!(m0.model.ranked.is_none(), "no scorer without ranked_steps");
    let cfg = TrainConfig {
        ranked_steps: 300,
        ..tiny_config()
    };
    let (m, _) = train(binding(POINTMAZE), &data, &cfg, 3, &mut |_| {}).unwrap();
    assert!(m.model.ranked.is_some());
    // the scorer is extra: the dynamics and the heads are the plain model's
    assert!(m.model.dynamics == m0.model.dynamics && m.model.heads == m0.model.heads);
    let path = dir.path().join("m.safetensors");
    m.save(&path).unwrap();
    let loaded = SpecModel::load(&path).unwrap();
    assert!(
        loaded.model.ranked == m.model.ranked,
        "the scorer did not round-trip"
    );
    let opts = |contrast| EvalOptions {
        horizon: 1,
        curve_horizon: 2,
        contrast,
        contrast_cem: contrast / 5,
    };
    let report = evaluate(&loaded, &data, opts(50), &mut |_| {}).unwrap();
    let ranked = report["ranked"]["success_auc"].as_f64().unwrap();
    assert!(ranked > 0.8, "training-set ranked AUC {ranked}");
    let s = report["verifier_score"]["success_auc"].as_f64().unwrap();
    assert!(
        s > 0.5,
        "the verifier's S does not rank successes first: {s}"
    );
    let c = &report["contrast"];
    assert_eq!(c["windows"], 50);
    for side in ["verifier_score", "ranked"] {
        for alt in ["gaussian", "zero", "shuffled"] {
            let r = c[side][alt]["demo_higher"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&r), "{side} {alt} {r}");
        }
    }
    // CEM maximises the verifier's S in the same model: its window outscores the recording
    // in most of the 10 windows it planned (by S; the ranked scorer is not what it optimised)
    let cem = &c["verifier_score"]["cem"];
    assert_eq!(cem["windows"], 10, "{c}");
    let higher = cem["cem_higher"].as_f64().unwrap();
    assert!(
        higher >= 0.6,
        "CEM above the recording in only {higher} of the windows: {c}"
    );
    assert!(cem["mean_gap"].as_f64().unwrap() < 0.0, "{c}");
    // the plain model reports no ranked scorer, and no contrast when not asked
    let r0 = evaluate(&m0, &data, opts(0), &mut |_| {}).unwrap();
    assert!(r0["ranked"].is_null() && r0["contrast"].is_null());
}

/// The retrieval table of a dataset (`SpecModel::retrieval`): every start with a whole window
/// after it, keyed by its encoded observation, valued by the recorded actions normalised as a
/// planner searches; a frame of the dataset finds its own window at distance ≈ 0. A dataset of
/// another scene and one too short for a window are refused, naming the file.
#[test]
fn retrieval_table_keys_every_window_by_its_encoded_start() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("train");
    let (episodes, steps) = (3, 30);
    write_dataset(&data, POINTMAZE, episodes, steps, 300);
    let cfg = TrainConfig {
        epochs: 1,
        head_epochs: 1,
        ..tiny_config()
    };
    let (m, _) = train(binding(POINTMAZE), &data, &cfg, 3, &mut |_| {}).unwrap();
    let horizon = 2;
    let span = horizon * m.frameskip();
    let table = m.retrieval(&data, horizon).unwrap();
    let per_episode = steps - span + 1;
    assert_eq!(table.len(), episodes * per_episode);
    let reader = evwm_sim::dataset::read::DatasetReader::open(&data).unwrap();
    let ea = reader.meta().action_dim;
    let len = reader.meta().views[0].image_len();
    let pd = reader.meta().proprio_dim;
    for e in 0..episodes {
        let (img, pro, act) = (
            reader.images(e, 0).unwrap(),
            reader.proprio(e).unwrap(),
            reader.actions(e).unwrap(),
        );
        for t in [0, 7, steps - span] {
            let z = m.encode(&img[t * len..(t + 1) * len], &pro[t * pd..(t + 1) * pd], 1);
            let (i, d) = table.nearest(&z).unwrap();
            // (0 up to the batched product's rounding: the table encodes a whole episode at once)
            assert_eq!(i, e * per_episode + t, "episode {e}, start {t}");
            assert!(d < 1e-6, "episode {e}, start {t}: distance {d}");
            let want = m.normalise_actions(&act[t * ea..(t + span) * ea]);
            assert_eq!(table.window(i), &want[..]);
            // normalised by the dynamics' statistics: not the raw actions
            assert_ne!(table.window(i), &act[t * ea..(t + span) * ea]);
        }
    }
    let wall = dir.path().join("wall");
    write_dataset(&wall, WALL, 1, 20, 0);
    let e = m.retrieval(&wall, horizon).unwrap_err().to_string();
    assert!(e.contains("dataset.json") && e.contains("scene"), "{e}");
    let e = m.retrieval(&data, 7).unwrap_err().to_string();
    assert!(e.contains("no window of 7 model steps"), "{e}");
}

/// A model of one frame of history and frameskip 1 (the rope's configuration) evaluates: its
/// first windows have no model step before them for the linear baseline, and are left out of
/// the rollout-error curves (they once indexed before the episode's start).
#[test]
fn a_one_frame_history_model_evaluates() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("train");
    write_dataset(&data, POINTMAZE, 2, 12, 500);
    let cfg = TrainConfig {
        history: 1,
        frameskip: 1,
        epochs: 1,
        head_epochs: 1,
        ..tiny_config()
    };
    let (m, _) = train(binding(POINTMAZE), &data, &cfg, 3, &mut |_| {}).unwrap();
    let opts = EvalOptions {
        horizon: 1,
        curve_horizon: 3,
        contrast: 0,
        contrast_cem: 0,
    };
    let report = evaluate(&m, &data, opts, &mut |_| {}).unwrap();
    let windows = report["channels"]["success"]["windows"].as_u64().unwrap();
    // every start with one step of future: 12 per episode of 12 steps
    assert_eq!(windows, 2 * 12, "{report}");
    // the curves leave out each episode's first start (no step before it)
    assert_eq!(report["rollout_error"]["windows"][0], 2 * 11, "{report}");
    assert!(rollout_svg(&report, "t").unwrap().starts_with("<svg"));
}

/// `"views": 2` (the tabletop's top and front cameras): the encoder reads both images of each
/// frame, one after the other, in training, in `encode_env` (what the planner encodes) and in
/// the retrieval table alike, so the encoding of a reset equals that of the dataset's first
/// frame of the same seed. More views than the dataset holds is refused, naming it; a one-view
/// model's stored configuration has no `views` key (files written before it read the same).
#[test]
fn a_two_view_encoder_reads_both_cameras_everywhere() {
    const STOVE: &str = include_str!("../../../specs/libero_goal/turn_on_the_stove.bddl");
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("train");
    write_dataset(&data, STOVE, 2, 20, 7);
    let cfg = TrainConfig {
        views: 2,
        input: evwm_learn::data::InputMode::ImagesProprio,
        latent_dim: 8,
        epochs: 1,
        head_epochs: 1,
        ..tiny_config()
    };
    let (m, _) = train(binding(STOVE), &data, &cfg, 3, &mut |_| {}).unwrap();
    assert_eq!(m.views(), 2);
    let reader = evwm_sim::dataset::read::DatasetReader::open(&data).unwrap();
    let len: usize = reader.meta().views.iter().map(|v| v.image_len()).sum();
    assert_eq!(m.encoder().input_dim(), len);
    // the planner's encoding of a reset = the dataset's frame 0 of the same seed
    let b = binding(STOVE);
    let task = evwm_sim::TaskSpec::from_graph(b.verifier.graph(), evwm_sim::EnvOptions::default())
        .unwrap();
    let mut env = task.build();
    env.reset(8);
    let live = m.encode_env(env.as_ref());
    let imgs = evwm_learn::data::episode_images(&reader, 1, 2).unwrap();
    let pd = reader.meta().proprio_dim;
    let stored = m.encode(&imgs[..len], &reader.proprio(1).unwrap()[..pd], 1);
    assert_eq!(live, stored);
    // the front view is what the second half of each frame holds
    let front = reader.images(1, 1).unwrap();
    assert_eq!(&imgs[len / 2..len], &front[..len / 2]);
    let table = m.retrieval(&data, 2).unwrap();
    let (i, d) = table.nearest(&live).unwrap();
    assert_eq!(i, table.len() / 2, "episode 1's first window");
    assert!(d < 1e-6);
    let e = train(
        binding(STOVE),
        &data,
        &TrainConfig {
            views: 3,
            ..cfg.clone()
        },
        3,
        &mut |_| {},
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("dataset.json") && e.contains("3 views"), "{e}");
    let one = TrainConfig { views: 1, ..cfg };
    assert!(one.to_json().get("views").is_none());
}
