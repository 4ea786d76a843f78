//! Evaluating a [`SpecModel`] on held-out episodes (`evwm eval-model`).
//!
//! Every start frame `t` with a full history and `H` model steps of future is a window. The
//! model rolls out autoregressively from the window's true (encoded) history under the
//! recorded actions — the heads never see the encoded true future — and:
//!
//! - per head channel at horizon `H`: the AUC (binary channels, against the labeler's 0/1;
//!   windows whose label is unknown are left out) or the MAE (continuous channels, in the
//!   label's units); the success AUC also on the windows whose goal is false at the start;
//! - the success AUC of the same heads on the *encoded true* future (what the dynamics'
//!   error costs);
//! - the state head: the labeler run on decoded states, `labels(ŝ_t, ŝ_{t+H})`, against the
//!   true labels (accuracy of binary channels, success AUC from the decoded goal margin,
//!   MAE of continuous channels);
//! - the feature rollout error against horizon: the mean squared error of the predicted
//!   state over its dimensions, each divided by its variance (the dynamics' stored state
//!   statistics), beside copying the last frame and linear extrapolation
//!   (`z_t + h (z_t − z_{t−1})`, model steps).

use crate::data::{finish_quantities, open_dataset, read_episodes, Cut, DataError, EpisodeArrays};
use crate::heads::ChannelKind;
use crate::spec_model::{head_rows, SpecModel};
use crate::train::{rollouts, starts, Start};
use std::path::Path;

pub const SCHEMA: &str = "evwm.model-eval/1";

/// Area under the ROC curve of `scores` for 0/1 `labels` (ties count ½); None with one class.
pub fn auc(scores: &[f64], labels: &[bool]) -> Option<f64> {
    let mut idx: Vec<usize> = (0..scores.len()).collect();
    idx.sort_by(|&a, &b| scores[a].total_cmp(&scores[b]));
    let (mut rank_sum, mut i) = (0f64, 0usize);
    let npos = labels.iter().filter(|&&l| l).count();
    let nneg = labels.len() - npos;
    if npos == 0 || nneg == 0 {
        return None;
    }
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && scores[idx[j + 1]] == scores[idx[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            if labels[k] {
                rank_sum += avg;
            }
        }
        i = j + 1;
    }
    Some((rank_sum - (npos * (npos + 1)) as f64 / 2.0) / (npos as f64 * nneg as f64))
}

/// Evaluation options.
#[derive(Clone, Copy, Debug)]
pub struct EvalOptions {
    pub horizon: usize,
    /// The rollout-error curve's longest horizon (model steps; at least `horizon`).
    pub curve_horizon: usize,
    /// Compare each window's recorded actions with Gaussian, zero and shuffled ones from the
    /// same start, on at most this many windows (0: not at all) ([`contrast`]).
    pub contrast: usize,
    /// Of those windows, the first this many also against CEM's window from the same start
    /// (the paper's offline "CEM > demo"; 0: none).
    pub contrast_cem: usize,
}

fn round(x: f64) -> serde_json::Value {
    if x.is_finite() {
        ((x * 1e6).round() / 1e6).into()
    } else {
        serde_json::Value::Null
    }
}

struct Acc {
    scores: Vec<f64>,
    labels: Vec<bool>,
    abs: f64,
    n: usize,
    correct: usize,
}

impl Acc {
    fn new() -> Acc {
        Acc {
            scores: vec![],
            labels: vec![],
            abs: 0.0,
            n: 0,
            correct: 0,
        }
    }
}

/// Evaluates `model` on every episode of `data` at `opts.horizon`; the report is the
/// `evwm.model-eval/1` JSON document.
pub fn evaluate(
    model: &SpecModel,
    data: &Path,
    opts: EvalOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<serde_json::Value, DataError> {
    let hm = model.meta.hmax;
    let h = opts.horizon;
    if h == 0 || h > hm {
        return Err(DataError(format!(
            "--horizon {h}: the model's heads were trained for horizons 1..={hm} model steps"
        )));
    }
    let binding = &model.binding;
    let reader = open_dataset(data, binding, model.meta.input.uses_images())?;
    let meta = reader.meta().clone();
    if meta.action_dim != model.meta.env_action_dim {
        return Err(DataError(format!(
            "`{}`: actions of {} values, the model's are {}",
            data.join("dataset.json").display(),
            meta.action_dim,
            model.meta.env_action_dim
        )));
    }
    if model.meta.input.uses_proprio() && meta.proprio_dim != model.meta.proprio_dim {
        return Err(DataError(format!(
            "`{}`: proprioception of {} values, the model's is {}",
            data.join("dataset.json").display(),
            meta.proprio_dim,
            model.meta.proprio_dim
        )));
    }
    let (s, fs, k) = (model.state_dim(), model.meta.frameskip, model.history());
    let a_env = model.meta.env_action_dim;
    let a = model.action_dim();
    let cut = Cut {
        frameskip: fs,
        hmax: hm,
    };
    let enc = model.meta.input.uses_images().then_some(model.encoder());
    let n_eps = meta.episodes;
    let mut eps: Vec<EpisodeArrays> = read_episodes(
        &reader,
        binding,
        enc,
        model.meta.input,
        cut,
        0..n_eps,
        &mut |e| progress(0.6 * (e + 1) as f64 / n_eps as f64),
    )?;
    let layout = binding.verifier.layout();
    finish_quantities(&mut eps, &model.state_spec, layout);

    let channels = model.model.heads.channels().to_vec();
    let c = channels.len();
    let success = channels.iter().position(|ch| ch.name == "success");
    let st: Vec<Start> = starts(&eps, s, fs, k, h);
    if st.is_empty() {
        return Err(DataError(format!(
            "`{}`: no window of {k} history and {h} future model steps ({fs} environment steps each) fits episodes of {} steps",
            data.display(),
            meta.steps
        )));
    }
    let hc = opts.curve_horizon.max(h);
    let (now, preds, acts) = rollouts(&model.model.dynamics, &eps, &st, a_env, fs, hc);
    progress(0.8);

    // heads on the rollouts and on the encoded true future
    let mut per: Vec<Acc> = (0..c).map(|_| Acc::new()).collect();
    let mut start_false = Acc::new();
    let mut encoded = Acc::new();
    let mut state_acc: Vec<Acc> = (0..c).map(|_| Acc::new()).collect();
    let mut state_success = Acc::new();
    let mut ranked = Acc::new();
    let mut scored = Acc::new();
    let schema = binding.verifier.schema();
    let margin_goal = schema.index("margin(goal)");
    let head_index: Vec<usize> = schema
        .channels
        .iter()
        .enumerate()
        .filter(|(_, ch)| ch.group != evwm_verify::Group::U)
        .map(|(i, _)| i)
        .collect();
    for chunk_start in (0..st.len()).step_by(2048) {
        let chunk = &st[chunk_start..(chunk_start + 2048).min(st.len())];
        let nb = chunk.len();
        let base = chunk_start;
        let mut x = crate::nn::Matrix::zeros(nb, 2 * s + model.state_spec.goal.len() + a + hm);
        let mut xe = x.clone();
        for (r, p) in chunk.iter().enumerate() {
            let i = base + r;
            let ep = &eps[p.episode];
            let row = head_rows(
                &now[i * s..(i + 1) * s],
                &preds[i * hc * s..(i + 1) * hc * s],
                &acts[i * hc * a..(i + 1) * hc * a],
                1,
                hc,
                h,
                &ep.goal,
                s,
                a,
                hm,
                true,
            );
            x.row_mut(r).copy_from_slice(row.row(0));
            let mut true_row = row.row(0).to_vec();
            let f = p.t + h * fs;
            true_row[..s].copy_from_slice(&ep.states[f * s..(f + 1) * s]);
            xe.row_mut(r).copy_from_slice(&true_row);
        }
        let pred = if model.heads_valid {
            Some((
                model.model.heads.predict(&x),
                model.model.heads.predict(&xe),
            ))
        } else {
            None
        };
        // the supervised verifier's S on the predicted events, and the ranked scorer
        let totals: Option<Vec<f64>> = pred.as_ref().map(|(pr, _)| {
            let ev = model.to_event_batch(&pr.values, &pr.uncertainty);
            model.score_events(&ev).iter().map(|sc| sc.total).collect()
        });
        let ranks: Option<Vec<f32>> = model
            .model
            .ranked
            .as_ref()
            .filter(|_| model.heads_valid)
            .map(|r| r.score(&x));
        // state head: decode ŝ_t (true z_t) and ŝ_{t+H} (rollout)
        let mut zs = Vec::with_capacity(2 * nb * s);
        for (r, _) in chunk.iter().enumerate() {
            let i = base + r;
            zs.extend_from_slice(&now[i * s..(i + 1) * s]);
        }
        for (r, _) in chunk.iter().enumerate() {
            let i = base + r;
            zs.extend_from_slice(&preds[(i * hc + h - 1) * s..(i * hc + h) * s]);
        }
        for (r, p) in chunk.iter().enumerate() {
            let ep = &eps[p.episode];
            let Some(lab) = ep.label(p.t, h, hm, c) else {
                continue;
            };
            let start_lab = ep.label(p.t, 0, hm, c);
            if let Some((pr, pe)) = &pred {
                for (j, ch) in channels.iter().enumerate() {
                    let (y, v) = (lab[j] as f64, pr.values.get(r, j) as f64);
                    match ch.kind {
                        ChannelKind::Binary => {
                            if y == 0.0 || y == 1.0 {
                                per[j].scores.push(v);
                                per[j].labels.push(y == 1.0);
                                per[j].correct += ((v > 0.5) == (y == 1.0)) as usize;
                                per[j].n += 1;
                                if Some(j) == success {
                                    encoded.scores.push(pe.values.get(r, j) as f64);
                                    encoded.labels.push(y == 1.0);
                                    if let Some(t) = &totals {
                                        scored.scores.push(t[r]);
                                        scored.labels.push(y == 1.0);
                                    }
                                    if let Some(rk) = &ranks {
                                        ranked.scores.push(rk[r] as f64);
                                        ranked.labels.push(y == 1.0);
                                    }
                                    if start_lab.is_some_and(|l| l[j] == 0.0) {
                                        start_false.scores.push(v);
                                        start_false.labels.push(y == 1.0);
                                    }
                                }
                            }
                        }
                        ChannelKind::Continuous => {
                            if y.is_finite() && v.is_finite() {
                                per[j].abs += (v - y).abs();
                                per[j].n += 1;
                            }
                        }
                    }
                }
            }
            // state head
            let ep_goal = &ep.goal;
            let d0 = &zs[r * s..(r + 1) * s];
            let d1 = &zs[(nb + r) * s..(nb + r + 1) * s];
            let dec = model.decode_states(&[d0, d1].concat(), 2, ep_goal);
            let ev = binding.verifier.labels(&dec[0], &dec[1]);
            for (j, ch) in channels.iter().enumerate() {
                let (y, v) = (lab[j] as f64, ev[head_index[j]]);
                match ch.kind {
                    ChannelKind::Binary => {
                        if y == 0.0 || y == 1.0 {
                            state_acc[j].correct += ((v > 0.5) == (y == 1.0)) as usize;
                            state_acc[j].n += 1;
                            state_acc[j].scores.push(v);
                            state_acc[j].labels.push(y == 1.0);
                            if Some(j) == success {
                                let m = margin_goal.map_or(v, |mi| ev[mi]);
                                state_success.scores.push(if m.is_finite() { m } else { v });
                                state_success.labels.push(y == 1.0);
                            }
                        }
                    }
                    ChannelKind::Continuous => {
                        if y.is_finite() && v.is_finite() {
                            state_acc[j].abs += (v - y).abs();
                            state_acc[j].n += 1;
                        }
                    }
                }
            }
        }
        progress(0.8 + 0.15 * (chunk_start + nb) as f64 / st.len() as f64);
    }

    let mut chans = serde_json::Map::new();
    if model.heads_valid {
        for (j, ch) in channels.iter().enumerate() {
            let acc = &per[j];
            let v = match ch.kind {
                ChannelKind::Binary => serde_json::json!({
                    "auc": auc(&acc.scores, &acc.labels).map_or(serde_json::Value::Null, round),
                    "accuracy": round(acc.correct as f64 / acc.n.max(1) as f64),
                    "windows": acc.n,
                    "positives": acc.labels.iter().filter(|&&l| l).count(),
                }),
                ChannelKind::Continuous => serde_json::json!({
                    "mae": round(acc.abs / acc.n.max(1) as f64),
                    "windows": acc.n,
                }),
            };
            chans.insert(ch.name.clone(), v);
        }
    }
    let mut state_chans = serde_json::Map::new();
    for (j, ch) in channels.iter().enumerate() {
        let acc = &state_acc[j];
        let v = match ch.kind {
            ChannelKind::Binary => serde_json::json!({
                "accuracy": round(acc.correct as f64 / acc.n.max(1) as f64),
                "auc": auc(&acc.scores, &acc.labels).map_or(serde_json::Value::Null, round),
                "windows": acc.n,
            }),
            ChannelKind::Continuous => serde_json::json!({
                "mae": round(acc.abs / acc.n.max(1) as f64),
                "windows": acc.n,
            }),
        };
        state_chans.insert(ch.name.clone(), v);
    }

    // rollout error against horizon
    let std = &model.model.dynamics.state_norm.std;
    let mut curve = (
        vec![0f64; hc],
        vec![0f64; hc],
        vec![0f64; hc],
        vec![0usize; hc],
    );
    for (i, p) in st.iter().enumerate() {
        // linear extrapolation needs the model step before the start: a one-frame history's
        // first window has none, and is left out of all three curves alike
        if p.t < fs {
            continue;
        }
        let ep = &eps[p.episode];
        let n = ep.frames(s);
        let zt = &ep.states[p.t * s..(p.t + 1) * s];
        let zp = &ep.states[(p.t - fs) * s..(p.t - fs + 1) * s];
        for hh in 1..=hc {
            let f = p.t + hh * fs;
            if f >= n {
                break;
            }
            let truth = &ep.states[f * s..(f + 1) * s];
            let pr = &preds[(i * hc + hh - 1) * s..(i * hc + hh) * s];
            let (mut em, mut ec, mut el) = (0f64, 0f64, 0f64);
            for d in 0..s {
                let var = (std[d] as f64).powi(2);
                let y = truth[d] as f64;
                em += (pr[d] as f64 - y).powi(2) / var;
                ec += (zt[d] as f64 - y).powi(2) / var;
                let lin = zt[d] as f64 + hh as f64 * (zt[d] as f64 - zp[d] as f64);
                el += (lin - y).powi(2) / var;
            }
            curve.0[hh - 1] += em / s as f64;
            curve.1[hh - 1] += ec / s as f64;
            curve.2[hh - 1] += el / s as f64;
            curve.3[hh - 1] += 1;
        }
    }
    let norm = |v: &[f64]| -> Vec<serde_json::Value> {
        v.iter()
            .zip(&curve.3)
            .map(|(x, &n)| round(x / n.max(1) as f64))
            .collect()
    };
    let contrast_report = if opts.contrast > 0 && model.heads_valid {
        contrast(model, &eps, &st, h, opts.contrast, opts.contrast_cem)
    } else {
        serde_json::Value::Null
    };
    progress(1.0);
    let success_auc =
        |acc: &Acc| auc(&acc.scores, &acc.labels).map_or(serde_json::Value::Null, round);
    let gap = |acc: &Acc| {
        let mean = |want: bool| {
            let v: Vec<f64> = acc
                .scores
                .iter()
                .zip(&acc.labels)
                .filter(|(x, &l)| l == want && x.is_finite())
                .map(|(x, _)| *x)
                .collect();
            v.iter().sum::<f64>() / v.len().max(1) as f64
        };
        round(mean(true) - mean(false))
    };
    Ok(serde_json::json!({
        "schema": SCHEMA,
        "problem": model.meta.problem,
        "horizon": h,
        "environment_steps": h * fs,
        "input": model.meta.input.name(),
        "dataset": {
            "dir": data.display().to_string(),
            "episodes": meta.episodes,
            "steps": meta.steps,
            "seeds": [meta.seed, meta.episode_seed(meta.episodes.saturating_sub(1))],
            "policy": meta.policy,
        },
        "windows": st.len(),
        "heads": if model.heads_valid { "learned" } else { "state head only (the learned heads do not match this spec's schema)" },
        "channels": chans,
        "success_goal_false_at_start": {
            "auc": success_auc(&start_false),
            "windows": start_false.labels.len(),
        },
        "success_on_encoded_future": {"auc": success_auc(&encoded)},
        "verifier_score": {
            "measure": "S = S_task + λ_s S_sem + λ_p S_phys − λ_u U of the predicted events (the spec's :verifier weights)",
            "success_auc": success_auc(&scored),
            "gap": gap(&scored),
            "windows": scored.labels.len(),
        },
        "ranked": if model.model.ranked.is_some() && model.heads_valid {
            serde_json::json!({
                "success_auc": success_auc(&ranked),
                "gap": gap(&ranked),
                "windows": ranked.labels.len(),
            })
        } else {
            serde_json::Value::Null
        },
        "contrast": contrast_report,
        "state_head": {
            "success_auc_from_margin": success_auc(&state_success),
            "channels": state_chans,
        },
        "rollout_error": {
            "measure": "mean squared error per state dimension over its variance",
            "horizons": (1..=hc).collect::<Vec<_>>(),
            "windows": curve.3,
            "model": norm(&curve.0),
            "copy_last": norm(&curve.1),
            "linear": norm(&curve.2),
        },
    }))
}

/// The recorded ("demonstration") action window of each of at most `max` windows (a seeded
/// subset) against three alternatives from the same start, rolled out by the model and
/// scored at horizon `h` by the supervised verifier (S of the predicted events) and by the
/// ranked scorer when the model has one: `gaussian` (i.i.d. N(0, 1) actions clipped to
/// [−1, 1]), `zero` (all zero) and `shuffled` (the recorded window of another start, a seeded
/// derangement). Reported: the fraction of windows where the demonstration scores strictly
/// higher, the ties, and the mean score gap demonstration − alternative.
///
/// With `cem` > 0, the first `cem` of those windows are also compared with `cem`: the window
/// CEM plans from the same start in the model (DINO-WM's defaults — 300 samples, 30 elites, 10
/// iterations — over `h` model steps, maximising the verifier's S on the predicted events, w_f
/// = 0, seeded by the window), the paper's offline "CEM > demo" on LIBERO-goal.
pub fn contrast(
    model: &SpecModel,
    eps: &[EpisodeArrays],
    st: &[Start],
    h: usize,
    max: usize,
    cem: usize,
) -> serde_json::Value {
    use crate::data::model_action;
    use crate::plan::cem::{self, CemConfig};
    use crate::plan::objective::{Objective, ObjectiveKind};
    use crate::plan::spec_world::SpecWorld;
    use crate::rng::Rng;
    let (s, k, fs) = (model.state_dim(), model.history(), model.meta.frameskip);
    let a_env = model.meta.env_action_dim;
    let a = model.action_dim();
    let mut rng = Rng::new(0x5eed_c0de);
    let mut pick: Vec<usize> = (0..st.len()).collect();
    rng.shuffle(&mut pick);
    pick.truncate(max);
    pick.sort_unstable();
    let n = pick.len();
    if n < 2 {
        return serde_json::Value::Null;
    }
    // each picked window's recorded actions
    let demo: Vec<Vec<f32>> = pick
        .iter()
        .map(|&i| {
            let p = st[i];
            let mut v = Vec::with_capacity(h * a);
            for j in 0..h {
                model_action(&eps[p.episode].actions, a_env, p.t, j, fs, &mut v);
            }
            v
        })
        .collect();
    // a derangement: window r takes the actions of window perm[r] != r
    let perm: Vec<usize> = (0..n).map(|r| (r + 1 + rng.below(n - 1)) % n).collect();
    const NAMES: [&str; 4] = ["gaussian", "zero", "shuffled", "cem"];
    let mut wins = [[0usize; 4]; 2];
    let mut ties = [[0usize; 4]; 2];
    let mut gaps = [[0f64; 4]; 2];
    let cem_n = cem.min(n);
    let verifier = &model.binding.verifier;
    let mut ws = crate::dynamics::RolloutWorkspace::default();
    let has_ranked = model.model.ranked.is_some();
    for (r, &i) in pick.iter().enumerate() {
        let p = st[i];
        let ep = &eps[p.episode];
        let mut hist = Vec::with_capacity(k * s);
        for j in 0..k {
            let f = p.t - (k - 1 - j) * fs;
            hist.extend_from_slice(&ep.states[f * s..(f + 1) * s]);
        }
        let mut acts = demo[r].clone();
        acts.extend((0..h * a).map(|_| rng.normal().clamp(-1.0, 1.0) as f32));
        acts.extend(std::iter::repeat_n(0.0, h * a));
        acts.extend_from_slice(&demo[perm[r]]);
        let now = &ep.states[p.t * s..(p.t + 1) * s];
        let with_cem = r < cem_n;
        if with_cem {
            let mut w = SpecWorld::new(model, hist.clone(), now.to_vec(), ep.goal.clone(), true);
            let mut obj = Objective::new(ObjectiveKind::EvWm { w_f: 0.0 }, None, Some(verifier))
                .expect("the verifier scores EV-WM");
            let cfg = CemConfig {
                horizon: h,
                seed: crate::rng::derive_seed(0xce3, r as u64),
                ..CemConfig::default()
            };
            let plan = cem::plan(&mut w, &mut obj, &cfg, None);
            let mut raw = Vec::new();
            model.raw_actions(&plan.actions, &mut raw);
            acts.extend_from_slice(&raw);
        }
        let lanes = if with_cem { 5 } else { 4 };
        let preds = model.rollout(&hist, &acts, lanes, h, &mut ws);
        let x = model.head_inputs(now, &preds, &acts, lanes, h, h, &ep.goal);
        let pr = model.model.heads.predict(&x);
        let ev = model.to_event_batch(&pr.values, &pr.uncertainty);
        let sv: Vec<f64> = model.score_events(&ev).iter().map(|c| c.total).collect();
        let rk: Option<Vec<f64>> = model
            .model
            .ranked
            .as_ref()
            .map(|m| m.score(&x).into_iter().map(f64::from).collect());
        for (v, scores) in [Some(sv), rk].into_iter().enumerate() {
            let Some(sc) = scores else { continue };
            for alt in 0..lanes - 1 {
                let d = sc[0] - sc[alt + 1];
                wins[v][alt] += usize::from(d > 0.0);
                ties[v][alt] += usize::from(d == 0.0);
                gaps[v][alt] += d;
            }
        }
    }
    let side = |v: usize| {
        let mut o = serde_json::Map::new();
        for (alt, name) in NAMES.iter().enumerate() {
            let m = if alt == 3 { cem_n } else { n };
            if m == 0 {
                continue;
            }
            let mut e = serde_json::json!({
                "demo_higher": round(wins[v][alt] as f64 / m as f64),
                "ties": ties[v][alt],
                "mean_gap": round(gaps[v][alt] / m as f64),
            });
            if alt == 3 {
                // the paper's measure: how often CEM's window scores strictly higher
                e["windows"] = m.into();
                e["cem_higher"] = round((m - wins[v][alt] - ties[v][alt]) as f64 / m as f64);
            }
            o.insert((*name).into(), e);
        }
        serde_json::Value::Object(o)
    };
    serde_json::json!({
        "windows": n,
        "verifier_score": side(0),
        "ranked": if has_ranked { side(1) } else { serde_json::Value::Null },
    })
}

/// The rollout-error curves of a report as an SVG line plot (log scale).
pub fn rollout_svg(report: &serde_json::Value, title: &str) -> Result<String, String> {
    use plotters::prelude::*;
    let re = &report["rollout_error"];
    let hs: Vec<f64> = re["horizons"]
        .as_array()
        .ok_or("no rollout_error in the report")?
        .iter()
        .filter_map(|v| v.as_f64())
        .collect();
    let series = |k: &str| -> Vec<(f64, f64)> {
        re[k]
            .as_array()
            .map(|a| {
                a.iter()
                    .zip(&hs)
                    .filter_map(|(v, &h)| v.as_f64().filter(|x| *x > 0.0).map(|x| (h, x)))
                    .collect()
            })
            .unwrap_or_default()
    };
    let lines = [
        ("model", series("model"), RGBColor(31, 119, 180)),
        (
            "copy last frame",
            series("copy_last"),
            RGBColor(255, 127, 14),
        ),
        (
            "linear extrapolation",
            series("linear"),
            RGBColor(44, 160, 44),
        ),
    ];
    let all: Vec<f64> = lines.iter().flat_map(|l| l.1.iter().map(|p| p.1)).collect();
    let (lo, hi) = all
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    if all.is_empty() {
        return Err("no finite rollout errors to plot".into());
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (640, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let hmax = hs.last().copied().unwrap_or(1.0);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(0.5f64..hmax + 0.5, (lo * 0.7..hi * 1.4).log_scale())
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("horizon (model steps)")
            .y_desc("normalised squared error")
            .draw()
            .map_err(|e| e.to_string())?;
        for (name, pts, color) in lines {
            chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                .map_err(|e| e.to_string())?
                .label(name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                });
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))
                .map_err(|e| e.to_string())?;
        }
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE.mix(0.9))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::auc;

    #[test]
    fn auc_of_perfect_reversed_and_tied_scores() {
        let l = [false, false, true, true];
        assert_eq!(auc(&[0.1, 0.2, 0.8, 0.9], &l), Some(1.0));
        assert_eq!(auc(&[0.9, 0.8, 0.2, 0.1], &l), Some(0.0));
        assert_eq!(auc(&[0.5; 4], &l), Some(0.5));
        assert_eq!(auc(&[0.1, 0.2], &[true, true]), None);
    }
}
