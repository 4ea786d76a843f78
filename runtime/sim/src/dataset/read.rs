//! Reading a dataset back from disk, episode by episode (the writer is [`super::Dataset::write`]).
//!
//! [`DatasetReader::open`] reads `dataset.json` and checks every array file against the shape it
//! declares (a missing, truncated or oversized file is refused, naming the file); nothing else is
//! read up front. [`DatasetReader::episode`] then reads one episode's proprioception, actions,
//! `u8` images and (format `evwm.dataset/2`) world states from their offsets, so a training
//! loop streams a 2.5 GB image set through a few megabytes of memory.
//!
//! Format `evwm.dataset/2` adds to `/1`: `states.jsonl`, every frame's `evwm.frame/1` record
//! (one line each, episode after episode, `steps + 1` per episode, in episode order whatever
//! the number of collecting threads), `states.idx` (`episodes + 1` little-endian `u64` byte
//! offsets of each episode's first line, the last one the file's length) and the episode's
//! `evwm.scene/1` record under `scene` in `dataset.json`. A `/1` dataset still opens; its
//! episodes have no states.

use evwm_stdlib::state::{Frame, Scene};
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// What is wrong with a dataset: the file and a sentence.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetError {
    pub path: PathBuf,
    pub message: String,
}

impl std::fmt::Display for DatasetError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}`: {}", self.path.display(), self.message)
    }
}
impl std::error::Error for DatasetError {}

fn err(path: &Path, message: impl Into<String>) -> DatasetError {
    DatasetError {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// One camera view's image file.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewInfo {
    pub name: String,
    pub file: PathBuf,
    pub height: usize,
    pub width: usize,
    pub channels: usize,
}

impl ViewInfo {
    /// Bytes per image.
    pub fn image_len(&self) -> usize {
        self.height * self.width * self.channels
    }
}

/// What `dataset.json` says, checked against the files.
#[derive(Clone, Debug, PartialEq)]
pub struct DatasetMeta {
    pub dir: PathBuf,
    /// 1 or 2.
    pub version: u32,
    pub task: String,
    pub policy: String,
    pub episodes: usize,
    pub steps: usize,
    /// The seed of episode 0 (episode `i` used `seed + i`).
    pub seed: u64,
    pub proprio_dim: usize,
    pub action_dim: usize,
    /// The views with images (empty without `--images`); the first is the top-down one.
    pub views: Vec<ViewInfo>,
    /// The scene record (format 2).
    pub scene: Option<Scene>,
    /// Whether every frame's world state is stored (format 2).
    pub has_states: bool,
}

impl DatasetMeta {
    /// Frames per episode (`steps + 1`).
    pub fn frames(&self) -> usize {
        self.steps + 1
    }
    /// Seed of episode `i`.
    pub fn episode_seed(&self, i: usize) -> u64 {
        self.seed.wrapping_add(i as u64)
    }
}

/// One episode read from disk.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EpisodeData {
    /// `(steps + 1) × proprio_dim`.
    pub proprio: Vec<f32>,
    /// `steps × action_dim`.
    pub actions: Vec<f32>,
    /// The first view's images, `(steps + 1) × H × W × 3` (empty without images).
    pub images: Vec<u8>,
    /// Every frame's world state (empty for a format-1 dataset).
    pub frames: Vec<Frame>,
}

/// A dataset directory opened for reading.
#[derive(Clone, Debug)]
pub struct DatasetReader {
    meta: DatasetMeta,
    state_offsets: Vec<u64>,
}

fn usize_field(v: &serde_json::Value, key: &str, path: &Path) -> Result<usize, DatasetError> {
    v.get(key)
        .and_then(|x| x.as_u64())
        .map(|x| x as usize)
        .ok_or_else(|| err(path, format!("`{key}` is missing or not a whole number")))
}

/// `{"file", "shape", "dtype"}` of an array: the file and its shape.
fn array_field(
    doc: &serde_json::Value,
    key: &str,
    path: &Path,
) -> Result<(String, Vec<usize>, String), DatasetError> {
    let a = doc
        .get(key)
        .ok_or_else(|| err(path, format!("no `{key}` array")))?;
    let file = a
        .get("file")
        .and_then(|f| f.as_str())
        .ok_or_else(|| err(path, format!("`{key}.file` is missing")))?;
    if file.contains('/') || file.contains('\\') || file.starts_with('.') {
        return Err(err(
            path,
            format!("`{key}.file` {file:?} is not a file name"),
        ));
    }
    let shape = a
        .get("shape")
        .and_then(|s| s.as_array())
        .and_then(|s| {
            s.iter()
                .map(|x| x.as_u64().map(|v| v as usize))
                .collect::<Option<Vec<_>>>()
        })
        .ok_or_else(|| {
            err(
                path,
                format!("`{key}.shape` is missing or not whole numbers"),
            )
        })?;
    let dtype = a
        .get("dtype")
        .and_then(|d| d.as_str())
        .unwrap_or("")
        .to_string();
    Ok((file.to_string(), shape, dtype))
}

fn check_size(path: &Path, expected: u64) -> Result<(), DatasetError> {
    let len = std::fs::metadata(path)
        .map_err(|e| err(path, format!("cannot read: {e}")))?
        .len();
    if len < expected {
        return Err(err(
            path,
            format!("truncated: {len} bytes, the dataset's shape needs {expected}"),
        ));
    }
    if len > expected {
        return Err(err(
            path,
            format!("{len} bytes, more than the {expected} the dataset's shape needs"),
        ));
    }
    Ok(())
}

fn read_at(path: &Path, offset: u64, len: usize) -> Result<Vec<u8>, DatasetError> {
    let mut f = std::fs::File::open(path).map_err(|e| err(path, format!("cannot open: {e}")))?;
    f.seek(SeekFrom::Start(offset))
        .map_err(|e| err(path, format!("cannot seek: {e}")))?;
    let mut buf = vec![0u8; len];
    f.read_exact(&mut buf)
        .map_err(|e| err(path, format!("cannot read {len} bytes at {offset}: {e}")))?;
    Ok(buf)
}

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

impl DatasetReader {
    /// Opens `dir` (its `dataset.json`), checking the format and every file's size.
    pub fn open(dir: &Path) -> Result<DatasetReader, DatasetError> {
        let json_path = dir.join("dataset.json");
        let text = std::fs::read_to_string(&json_path).map_err(|e| {
            err(
                &json_path,
                format!(
                    "cannot read: {e} (is `{}` a dataset directory?)",
                    dir.display()
                ),
            )
        })?;
        let doc: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| err(&json_path, format!("not JSON: {e}")))?;
        let version = match doc.get("format").and_then(|f| f.as_str()) {
            Some("evwm.dataset/1") => 1,
            Some("evwm.dataset/2") => 2,
            other => {
                return Err(err(
                    &json_path,
                    format!(
                        "format is {other:?}, not an evwm dataset (\"evwm.dataset/1\" or \"evwm.dataset/2\")"
                    ),
                ))
            }
        };
        let p = &json_path;
        let episodes = usize_field(&doc, "episodes", p)?;
        let steps = usize_field(&doc, "steps", p)?;
        let (pf, ps, _) = array_field(&doc, "proprio", p)?;
        let (af, ash, _) = array_field(&doc, "actions", p)?;
        if ps.len() != 3 || ps[0] != episodes || ps[1] != steps + 1 {
            return Err(err(
                p,
                format!(
                    "`proprio.shape` {ps:?} is not [{episodes}, {}, dim]",
                    steps + 1
                ),
            ));
        }
        if ash.len() != 3 || ash[0] != episodes || ash[1] != steps {
            return Err(err(
                p,
                format!("`actions.shape` {ash:?} is not [{episodes}, {steps}, dim]"),
            ));
        }
        let (proprio_dim, action_dim) = (ps[2], ash[2]);
        let frames = (episodes as u64) * (steps as u64 + 1);
        check_size(&dir.join(&pf), frames * proprio_dim as u64 * 4)?;
        check_size(
            &dir.join(&af),
            episodes as u64 * steps as u64 * action_dim as u64 * 4,
        )?;
        let mut views = Vec::new();
        if let Some(vs) = doc.get("views").and_then(|v| v.as_array()) {
            for (k, v) in vs.iter().enumerate() {
                let wrap = serde_json::json!({ "v": v });
                let (file, shape, dtype) = array_field(&wrap, "v", p)?;
                let name = v
                    .get("name")
                    .and_then(|n| n.as_str())
                    .unwrap_or("top")
                    .to_string();
                if shape.len() != 5
                    || shape[0] != episodes
                    || shape[1] != steps + 1
                    || dtype != "u8"
                {
                    return Err(err(p, format!("view {k} (`{name}`): shape {shape:?} / dtype {dtype:?} is not [{episodes}, {}, H, W, C] u8", steps + 1)));
                }
                let info = ViewInfo {
                    name,
                    file: dir.join(&file),
                    height: shape[2],
                    width: shape[3],
                    channels: shape[4],
                };
                check_size(&info.file, frames * info.image_len() as u64)?;
                views.push(info);
            }
        } else if doc.get("obs").is_some_and(|o| !o.is_null()) {
            let (file, shape, _) = array_field(&doc, "obs", p)?;
            if shape.len() != 5 {
                return Err(err(
                    p,
                    format!("`obs.shape` {shape:?} is not 5-dimensional"),
                ));
            }
            let info = ViewInfo {
                name: "top".into(),
                file: dir.join(&file),
                height: shape[2],
                width: shape[3],
                channels: shape[4],
            };
            check_size(&info.file, frames * info.image_len() as u64)?;
            views.push(info);
        }
        let seed = doc
            .get("seeds")
            .and_then(|s| s.get("first"))
            .and_then(|f| f.as_u64())
            .unwrap_or(0);
        let scene = match doc.get("scene") {
            Some(s) if !s.is_null() => Some(
                serde_json::from_value::<Scene>(s.clone())
                    .map_err(|e| err(p, format!("`scene` is not an evwm.scene/1 record: {e}")))?,
            ),
            _ => None,
        };
        let mut state_offsets = Vec::new();
        let mut has_states = false;
        if version >= 2 {
            let st = doc
                .get("states")
                .ok_or_else(|| err(p, "format 2 without `states`"))?;
            let file = st
                .get("file")
                .and_then(|f| f.as_str())
                .unwrap_or("states.jsonl");
            let index = st
                .get("index")
                .and_then(|f| f.as_str())
                .unwrap_or("states.idx");
            let idx_path = dir.join(index);
            check_size(&idx_path, (episodes as u64 + 1) * 8)?;
            let bytes = std::fs::read(&idx_path)
                .map_err(|e| err(&idx_path, format!("cannot read: {e}")))?;
            state_offsets = bytes
                .chunks_exact(8)
                .map(|c| u64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
                .collect();
            if state_offsets.first() != Some(&0) || state_offsets.windows(2).any(|w| w[1] < w[0]) {
                return Err(err(
                    &idx_path,
                    "the episode offsets do not start at 0 and increase",
                ));
            }
            let states_path = dir.join(file);
            check_size(&states_path, *state_offsets.last().unwrap_or(&0))?;
            has_states = true;
        }
        let meta = DatasetMeta {
            dir: dir.to_path_buf(),
            version,
            task: doc
                .get("task")
                .and_then(|t| t.as_str())
                .unwrap_or("")
                .to_string(),
            policy: doc
                .get("policy")
                .and_then(|t| t.as_str())
                .unwrap_or("")
                .to_string(),
            episodes,
            steps,
            seed,
            proprio_dim,
            action_dim,
            views,
            scene,
            has_states,
        };
        Ok(DatasetReader {
            meta,
            state_offsets,
        })
    }

    pub fn meta(&self) -> &DatasetMeta {
        &self.meta
    }

    fn check_episode(&self, i: usize) -> Result<(), DatasetError> {
        if i >= self.meta.episodes {
            return Err(err(
                &self.meta.dir.join("dataset.json"),
                format!(
                    "episode {i} asked for, the dataset has {}",
                    self.meta.episodes
                ),
            ));
        }
        Ok(())
    }

    /// Episode `i`'s proprioception, `(steps + 1) × proprio_dim`.
    pub fn proprio(&self, i: usize) -> Result<Vec<f32>, DatasetError> {
        self.check_episode(i)?;
        let m = &self.meta;
        let len = m.frames() * m.proprio_dim * 4;
        Ok(f32s(&read_at(
            &m.dir.join("proprio.f32"),
            (i * len) as u64,
            len,
        )?))
    }

    /// Episode `i`'s actions, `steps × action_dim`.
    pub fn actions(&self, i: usize) -> Result<Vec<f32>, DatasetError> {
        self.check_episode(i)?;
        let m = &self.meta;
        let len = m.steps * m.action_dim * 4;
        Ok(f32s(&read_at(
            &m.dir.join("actions.f32"),
            (i * len) as u64,
            len,
        )?))
    }

    /// Episode `i`'s images of view `view` (`(steps + 1)` images, HWC `u8`).
    pub fn images(&self, i: usize, view: usize) -> Result<Vec<u8>, DatasetError> {
        self.check_episode(i)?;
        let m = &self.meta;
        let v = m.views.get(view).ok_or_else(|| {
            err(
                &m.dir.join("dataset.json"),
                format!("no image view {view} (collect with --images)"),
            )
        })?;
        let len = m.frames() * v.image_len();
        read_at(&v.file, (i as u64) * len as u64, len)
    }

    /// Episode `i`'s world states, one `evwm.frame/1` record per frame.
    pub fn frames(&self, i: usize) -> Result<Vec<Frame>, DatasetError> {
        self.check_episode(i)?;
        let m = &self.meta;
        let path = m.dir.join("states.jsonl");
        if !m.has_states {
            return Err(err(
                &m.dir.join("dataset.json"),
                "format evwm.dataset/1 stores no world states; collect it again with this evwm (format evwm.dataset/2)",
            ));
        }
        let (a, b) = (self.state_offsets[i], self.state_offsets[i + 1]);
        let bytes = read_at(&path, a, (b - a) as usize)?;
        let text = std::str::from_utf8(&bytes)
            .map_err(|e| err(&path, format!("episode {i}: not UTF-8: {e}")))?;
        let frames: Vec<Frame> = text
            .lines()
            .enumerate()
            .map(|(k, l)| {
                serde_json::from_str::<Frame>(l).map_err(|e| {
                    err(
                        &path,
                        format!("episode {i}, frame {k}: not an evwm.frame/1 record: {e}"),
                    )
                })
            })
            .collect::<Result<_, _>>()?;
        if frames.len() != m.frames() {
            return Err(err(
                &path,
                format!(
                    "episode {i} has {} frames, the dataset says {}",
                    frames.len(),
                    m.frames()
                ),
            ));
        }
        Ok(frames)
    }

    /// Everything of episode `i` (images of the first view, when there are images).
    pub fn episode(&self, i: usize) -> Result<EpisodeData, DatasetError> {
        Ok(EpisodeData {
            proprio: self.proprio(i)?,
            actions: self.actions(i)?,
            images: if self.meta.views.is_empty() {
                Vec::new()
            } else {
                self.images(i, 0)?
            },
            frames: if self.meta.has_states {
                self.frames(i)?
            } else {
                Vec::new()
            },
        })
    }
}

/// An episode's frames as `states.jsonl` lines (what the writer stores).
pub fn frames_jsonl(frames: &[Frame]) -> Vec<u8> {
    let mut out = Vec::new();
    for f in frames {
        // Frames are plain data: serialising them cannot fail.
        if let Ok(line) = serde_json::to_vec(f) {
            out.extend_from_slice(&line);
        }
        out.push(b'\n');
    }
    out
}
