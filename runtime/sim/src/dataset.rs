//! Collecting many episodes in parallel: trajectories (proprioceptive states, actions and, on
//! request, 64×64 observation images) as flat little-endian arrays, optionally each episode's
//! MCAP log too.
//!
//! Episode `i` uses seed `seed + i`, so a dataset is the same whatever the number of threads.
//!
//! On disk (`Dataset::write`): `DIR/dataset.json` (format `evwm.dataset/2`: task, episodes,
//! steps, dims, seeds, policy, the scene record), `DIR/proprio.f32` (episodes × (steps+1) × proprio_dim),
//! `DIR/actions.f32` (episodes × steps × action_dim), `DIR/obs.u8` (episodes × (steps+1) × 64 ×
//! 64 × 3, when images were asked for; the task's first view, top-down) and `DIR/obs_<view>.u8`
//! for each further view (the tabletop's `front`), all row-major little-endian, and every
//! frame's world state: `DIR/states.jsonl` (one `evwm.frame/1` record per line, episode after
//! episode) with `DIR/states.idx` (each episode's byte offset; [`read`] says how). [`read`]
//! reads it all back, episode by episode. When the caller judged the
//! episodes ([`Dataset::success`], the `evwm dataset` command does, with the compiled goal on
//! each episode's last frame), `dataset.json` lists the verdicts too.
//!
//! Images need not be held in memory (2000 × 101 frames are 2.5 GB): with `keep_images` off,
//! each episode's images go to the callback only, and [`ObsFile`] writes them at their offset.

pub mod read;

use super::policy::PolicyKind;
use super::render::Image;
use super::{run_episode, run_episode_with, Env, Rollout};

/// What to collect.
#[derive(Clone, Debug)]
pub struct Collect {
    pub episodes: usize,
    pub steps: usize,
    pub seed: u64,
    pub policy: PolicyKind,
    pub images: bool,
    /// Keep the images in [`Dataset::images`]; otherwise each episode's images are only handed
    /// to the callback (which can write them out), so memory stays bounded.
    pub keep_images: bool,
    pub jobs: usize,
}

/// A collected dataset in memory.
#[derive(Clone, Debug, Default)]
pub struct Dataset {
    pub task: String,
    pub episodes: usize,
    pub steps: usize,
    pub seed: u64,
    pub proprio_dim: usize,
    pub action_dim: usize,
    pub proprio: Vec<f32>,
    pub actions: Vec<f32>,
    pub images: Option<Vec<u8>>,
    /// The task's camera views; `images` holds the first, `view_images` (when held) the others.
    pub views: Vec<String>,
    pub view_images: Vec<Vec<u8>>,
    /// Every frame's `evwm.frame/1` record, one JSON line each, episodes in order.
    pub states: Vec<u8>,
    /// Byte offset of each episode's first line in `states`, and `states.len()` last.
    pub state_offsets: Vec<u64>,
    /// The scene record every episode shares.
    pub scene: Option<evwm_stdlib::state::Scene>,
    /// Per episode, in episode order: whether the spec's goal held at its last frame, and how
    /// that was judged (e.g. "goal at the last frame, profile libero"); set by the caller.
    pub success: Option<(String, Vec<bool>)>,
}

/// One collected episode: its arrays, and the episode itself when `keep` asked for it.
pub struct Collected {
    pub proprio: Vec<f32>,
    pub actions: Vec<f32>,
    pub images: Vec<u8>,
    /// The other views' images ([`Env::views`] after the first), each laid out as `images`.
    pub views: Vec<Vec<u8>>,
    /// The episode's frames as `states.jsonl` lines.
    pub states: Vec<u8>,
    pub episode: Option<Rollout>,
    /// The episode's last frame (what a verdict on the episode's end reads).
    pub last: evwm_stdlib::state::Frame,
}

/// Run one episode of a collection on `env`.
pub fn collect_one(env: &mut dyn Env, c: &Collect, i: usize, keep: bool) -> Collected {
    let mut policy = c.policy.build();
    let seed = c.seed.wrapping_add(i as u64);
    let mut images = Vec::new();
    let mut views = vec![Vec::new(); env.views().len().saturating_sub(1)];
    let ep = if c.images {
        // Images are drawn as the episode runs (the env holds one state at a time).
        let mut img = Image::observation();
        run_episode_with(env, policy.as_mut(), seed, c.steps, |env| {
            env.render(&mut img);
            images.extend_from_slice(&img.rgb);
            for (k, v) in views.iter_mut().enumerate() {
                env.render_view(k + 1, &mut img);
                v.extend_from_slice(&img.rgb);
            }
        })
    } else {
        run_episode(env, policy.as_mut(), seed, c.steps)
    };
    Collected {
        proprio: ep.proprio.iter().flatten().map(|&x| x as f32).collect(),
        actions: ep.actions.iter().flatten().map(|&x| x as f32).collect(),
        images,
        views: if c.images { views } else { Vec::new() },
        states: read::frames_jsonl(&ep.frames),
        last: ep.frames.last().cloned().unwrap_or_default(),
        episode: keep.then_some(ep),
    }
}

/// Collect `c.episodes` episodes on `c.jobs` threads, each thread with its own environment from
/// `make_env`. `on_episode(i, &collected)` is called as each finishes (any order; e.g. to write
/// its log and advance a progress bar), with the whole [`Rollout`] when `with_episodes` asks for
/// it; the episode is dropped after the callback, and the arrays come back in episode order.
pub fn collect(
    make_env: &(dyn Fn() -> Box<dyn Env> + Sync),
    c: &Collect,
    with_episodes: bool,
    on_episode: &(dyn Fn(usize, &Collected) + Sync),
) -> Dataset {
    use rayon::prelude::*;
    let jobs = c.jobs.max(1).min(c.episodes.max(1));
    let probe = make_env();
    let one = |env: &mut Box<dyn Env>, i: usize| {
        let mut r = collect_one(env.as_mut(), c, i, with_episodes);
        on_episode(i, &r);
        r.episode = None;
        if !c.keep_images {
            r.images = Vec::new();
            r.views = Vec::new();
        }
        r
    };
    // Each rayon job makes its own environment (episodes depend only on their seeds).
    let parts: Vec<Collected> = match rayon::ThreadPoolBuilder::new().num_threads(jobs).build() {
        Ok(pool) if jobs > 1 => pool.install(|| {
            (0..c.episodes)
                .into_par_iter()
                .map_init(make_env, one)
                .collect()
        }),
        _ => {
            let mut env = make_env();
            (0..c.episodes).map(|i| one(&mut env, i)).collect()
        }
    };
    let mut d = Dataset {
        task: probe.name().to_string(),
        episodes: c.episodes,
        steps: c.steps,
        seed: c.seed,
        proprio_dim: probe.proprio_dim(),
        action_dim: probe.action_dim(),
        images: (c.images && c.keep_images).then(Vec::new),
        views: probe.views().iter().map(|v| v.to_string()).collect(),
        scene: Some(probe.scene()),
        state_offsets: vec![0],
        ..Dataset::default()
    };
    if c.images && c.keep_images {
        d.view_images = vec![Vec::new(); d.views.len().saturating_sub(1)];
    }
    for r in parts {
        d.proprio.extend_from_slice(&r.proprio);
        d.actions.extend_from_slice(&r.actions);
        d.states.extend_from_slice(&r.states);
        d.state_offsets.push(d.states.len() as u64);
        if let Some(im) = d.images.as_mut() {
            im.extend_from_slice(&r.images);
        }
        for (all, v) in d.view_images.iter_mut().zip(&r.views) {
            all.extend_from_slice(v);
        }
    }
    d
}

/// The file of view `k` (named `name`): `obs.u8` for the first, `obs_<name>.u8` for the others.
pub fn view_file(k: usize, name: &str) -> String {
    if k == 0 {
        "obs.u8".to_string()
    } else {
        format!("obs_{name}.u8")
    }
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

impl Dataset {
    /// The `dataset.json` description.
    pub fn describe(&self, policy: &str, images: bool) -> serde_json::Value {
        serde_json::json!({
            "format": "evwm.dataset/2",
            "task": self.task,
            "episodes": self.episodes,
            "steps": self.steps,
            "seeds": {"first": self.seed, "last": self.seed.wrapping_add(self.episodes.saturating_sub(1) as u64)},
            "policy": policy,
            "proprio": {"file": "proprio.f32", "shape": [self.episodes, self.steps + 1, self.proprio_dim], "dtype": "f32le"},
            "actions": {"file": "actions.f32", "shape": [self.episodes, self.steps, self.action_dim], "dtype": "f32le"},
            "obs": images.then(|| serde_json::json!({"file": "obs.u8", "shape": [self.episodes, self.steps + 1, 64, 64, 3], "dtype": "u8"})),
            "views": images.then(|| self.views.iter().enumerate().map(|(k, v)| serde_json::json!({
                "name": v,
                "file": view_file(k, v),
                "shape": [self.episodes, self.steps + 1, 64, 64, 3],
                "dtype": "u8",
            })).collect::<Vec<_>>()),
        "states": {"file": "states.jsonl", "index": "states.idx", "records": "evwm.frame/1", "frames_per_episode": self.steps + 1},
            "scene": self.scene,
            "success": self.success.as_ref().map(|(how, v)| serde_json::json!({
                "judged_by": how,
                "count": v.iter().filter(|&&x| x).count(),
                "episodes": v,
            })),
        })
    }

    /// Write the arrays and `dataset.json` into `dir` (created if missing). `obs.u8` is written
    /// from [`Dataset::images`] when held; `images_written` says the caller streamed it.
    pub fn write(
        &self,
        dir: &std::path::Path,
        policy: &str,
        images_written: bool,
    ) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        std::fs::write(dir.join("proprio.f32"), f32_bytes(&self.proprio))?;
        std::fs::write(dir.join("actions.f32"), f32_bytes(&self.actions))?;
        std::fs::write(dir.join("states.jsonl"), &self.states)?;
        let idx: Vec<u8> = self
            .state_offsets
            .iter()
            .flat_map(|o| o.to_le_bytes())
            .collect();
        std::fs::write(dir.join("states.idx"), idx)?;
        if let Some(im) = &self.images {
            std::fs::write(dir.join("obs.u8"), im)?;
            for (k, v) in self.view_images.iter().enumerate() {
                std::fs::write(dir.join(view_file(k + 1, &self.views[k + 1])), v)?;
            }
        }
        let images = images_written || self.images.is_some();
        let doc = serde_json::to_string_pretty(&self.describe(policy, images)).unwrap_or_default();
        std::fs::write(dir.join("dataset.json"), doc + "\n")
    }
}

/// `obs.u8` written episode by episode at each episode's offset, in any order.
pub struct ObsFile {
    file: std::sync::Mutex<std::fs::File>,
    per_episode: u64,
}

impl ObsFile {
    /// Create the file at its full size (episodes × (steps + 1) 64×64 RGB images).
    pub fn create(
        path: &std::path::Path,
        episodes: usize,
        steps: usize,
    ) -> std::io::Result<ObsFile> {
        let per_episode =
            (steps as u64 + 1) * (super::render::SIZE * super::render::SIZE * 3) as u64;
        let file = std::fs::File::create(path)?;
        file.set_len(per_episode * episodes as u64)?;
        Ok(ObsFile {
            file: std::sync::Mutex::new(file),
            per_episode,
        })
    }

    /// Write episode `i`'s images.
    pub fn write(&self, i: usize, images: &[u8]) -> std::io::Result<()> {
        use std::io::{Seek, SeekFrom, Write};
        let mut f = self
            .file
            .lock()
            .map_err(|_| std::io::Error::other("obs.u8 writer poisoned"))?;
        f.seek(SeekFrom::Start(i as u64 * self.per_episode))?;
        f.write_all(images)
    }
}
