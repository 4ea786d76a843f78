//! From a spec and a dataset to training arrays: the task binding (the spec's compiled
//! verifier in its simulated scene), the world-state quantities the state head decodes, and
//! episodes read from disk (`evwm_sim::dataset::read`) into model states, goal inputs and
//! labels.
//!
//! **Labels are the labeler's.** For a window that starts at frame `t` and a horizon of `h`
//! model steps (`h · frameskip` environment steps), the label vector is
//! `Verifier::labels(s_t, s_{t + h·frameskip})` on the dataset's true states, one value per
//! channel of `Verifier::schema()`. Nothing is hand-made: a new spec of the same scene is
//! relabelled from the stored states.
//!
//! **Quantities.** The state head decodes world-state quantities by *entity name* (so a
//! model serves every spec of its scene, whose layouts differ): each entity's position
//! components, rotation-matrix entries and each joint. On the training set each quantity is
//! classified once: *dynamic* (changes within some episode: the state head predicts it),
//! *goal* (constant within every episode but not across them, e.g. PointMaze's `goal_1`:
//! an input, since the goal changes per episode and a planner knows it), or *constant*
//! (stored in the model). A quantity missing from some frame is left unknown.

use crate::encoder::{Encoder, LinearEncoder};
use crate::heads::Channel;
use evwm_sim::dataset::read::{DatasetError, DatasetReader};
use evwm_stdlib::state::{Frame, Scene};
use evwm_stdlib::world::{Layout, WorldState};
use evwm_verify::verifier::Group;
use evwm_verify::{Profile, Verifier};
use std::path::Path;

/// A spec compiled for its simulated scene: the verifier whose labeler and schema the model
/// is trained with.
#[derive(Clone, Debug)]
pub struct TaskBinding {
    pub verifier: Verifier,
    pub scene: Scene,
    /// The spec's problem name.
    pub problem: String,
    pub spec_text: String,
}

/// FNV-1a, 64 bit.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

impl TaskBinding {
    /// Compiles `text` with `domains` and builds its verifier in the simulated task's scene.
    pub fn from_spec(
        text: &str,
        domains: &evwm_compiler::DomainSet,
        profile: Profile,
    ) -> Result<TaskBinding, String> {
        let out = evwm_compiler::compile(text, domains);
        let Some(graph) = out.graph else {
            let first = out
                .diagnostics
                .iter()
                .find(|d| d.is_error())
                .map(|d| format!(": {} {}", d.code, d.message))
                .unwrap_or_default();
            return Err(format!("the spec does not compile{first}"));
        };
        TaskBinding::from_graph(graph, text, profile)
    }

    /// The binding of a compiled graph (its scene from the simulator the spec describes).
    pub fn from_graph(
        graph: evwm_compiler::graph::Graph,
        text: &str,
        profile: Profile,
    ) -> Result<TaskBinding, String> {
        let task = evwm_sim::TaskSpec::from_graph(&graph, evwm_sim::EnvOptions::default())
            .map_err(|e| e.to_string())?;
        let scene = task.build().scene();
        let problem = graph.problem.clone();
        let verifier = Verifier::new(graph, Some(&scene), profile);
        Ok(TaskBinding {
            verifier,
            scene,
            problem,
            spec_text: text.to_string(),
        })
    }

    /// The event schema as `group name` lines (what the hash covers).
    pub fn schema_text(&self) -> String {
        self.verifier
            .schema()
            .channels
            .iter()
            .map(|c| format!("{} {}\n", c.group.name(), c.name))
            .collect()
    }

    /// A hash of the compiled event schema (channel groups and names, in order).
    pub fn schema_hash(&self) -> String {
        format!("fnv1a64:{:016x}", fnv1a(self.schema_text().as_bytes()))
    }

    /// The heads' channels: every schema channel except U (which comes from the model's own
    /// confidence); b and s binary, r and q continuous.
    pub fn head_channels(&self) -> Vec<Channel> {
        head_channels(&self.verifier)
    }

    /// Index of the `success` channel among the head channels.
    pub fn success_head_channel(&self) -> Option<usize> {
        self.head_channels()
            .iter()
            .position(|c| c.name == "success")
    }

    pub fn scene_signature(&self) -> serde_json::Value {
        scene_signature(&self.scene)
    }
}

/// The non-U channels of a verifier's schema, as head channels.
pub fn head_channels(v: &Verifier) -> Vec<Channel> {
    v.schema()
        .channels
        .iter()
        .filter(|c| c.group != Group::U)
        .map(|c| match c.group {
            Group::B | Group::S => Channel::binary(&c.name),
            _ => Channel::continuous(&c.name),
        })
        .collect()
}

/// What identifies a scene: its task name and its entities' names and kinds.
pub fn scene_signature(scene: &Scene) -> serde_json::Value {
    let entities: Vec<String> = scene
        .entities
        .iter()
        .map(|(name, e)| {
            let kind = serde_json::to_value(e.kind)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default();
            format!("{name}:{kind}")
        })
        .collect();
    serde_json::json!({"task": scene.task, "entities": entities})
}

/// A short description of a scene signature for messages.
pub fn describe_signature(sig: &serde_json::Value) -> String {
    let task = sig.get("task").and_then(|t| t.as_str()).unwrap_or("?");
    let ents: Vec<&str> = sig
        .get("entities")
        .and_then(|e| e.as_array())
        .map(|a| {
            a.iter()
                .filter_map(|x| x.as_str())
                .map(|s| s.split(':').next().unwrap_or(s))
                .collect()
        })
        .unwrap_or_default();
    format!("`{task}` (entities {})", ents.join(", "))
}

/// One world-state quantity, by name.
#[derive(Clone, Debug, PartialEq)]
pub enum Quantity {
    Pos { entity: String, axis: usize },
    Rot { entity: String, index: usize },
    Joint { name: String },
}

impl Quantity {
    pub fn name(&self) -> String {
        match self {
            Quantity::Pos { entity, axis } => format!("{entity}.pos.{}", ["x", "y", "z"][*axis]),
            Quantity::Rot { entity, index } => format!("{entity}.rot.{index}"),
            Quantity::Joint { name } => format!("joint.{name}"),
        }
    }

    pub fn parse(s: &str) -> Option<Quantity> {
        if let Some(j) = s.strip_prefix("joint.") {
            return Some(Quantity::Joint { name: j.into() });
        }
        let (entity, rest) = s
            .rsplit_once(".pos.")
            .map(|(e, r)| (e, ("pos", r)))
            .or_else(|| s.rsplit_once(".rot.").map(|(e, r)| (e, ("rot", r))))?;
        match rest {
            ("pos", a) => Some(Quantity::Pos {
                entity: entity.into(),
                axis: ["x", "y", "z"].iter().position(|x| *x == a)?,
            }),
            (_, i) => Some(Quantity::Rot {
                entity: entity.into(),
                index: i.parse().ok().filter(|&i: &usize| i < 9)?,
            }),
        }
    }

    /// Its value in a state of `layout` (None: not in the layout or unknown there).
    pub fn read(&self, layout: &Layout, st: &WorldState) -> Option<f64> {
        match self {
            Quantity::Pos { entity, axis } => {
                st.pos.get(layout.slot(entity)? as usize)?.map(|p| p[*axis])
            }
            Quantity::Rot { entity, index } => st
                .rot
                .get(layout.slot(entity)? as usize)?
                .map(|r| r[(index / 3, index % 3)]),
            Quantity::Joint { name } => *st.joints.get(layout.joint_slot(name)? as usize)?,
        }
    }
}

/// Every quantity a layout's states can hold.
pub fn all_quantities(layout: &Layout) -> Vec<Quantity> {
    let mut q = Vec::new();
    for e in layout.entities() {
        for axis in 0..3 {
            q.push(Quantity::Pos {
                entity: e.name.clone(),
                axis,
            });
        }
        for index in 0..9 {
            q.push(Quantity::Rot {
                entity: e.name.clone(),
                index,
            });
        }
    }
    for j in layout.joint_names() {
        q.push(Quantity::Joint { name: j.clone() });
    }
    q
}

/// The quantities the state head decodes, the goal inputs and the constants.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StateSpec {
    pub dynamic: Vec<Quantity>,
    pub goal: Vec<Quantity>,
    pub constants: Vec<(Quantity, f64)>,
}

impl StateSpec {
    /// Classifies every quantity over episodes of states (see the module docs).
    pub fn fit(layout: &Layout, episodes: &[Vec<WorldState>]) -> StateSpec {
        let mut spec = StateSpec::default();
        let tol = 1e-9;
        'q: for q in all_quantities(layout) {
            let mut first_global: Option<f64> = None;
            let (mut varies_within, mut varies_across) = (false, false);
            for ep in episodes {
                let mut first: Option<f64> = None;
                for st in ep {
                    let Some(v) = q.read(layout, st) else {
                        continue 'q;
                    };
                    if !v.is_finite() {
                        continue 'q;
                    }
                    let f = *first.get_or_insert(v);
                    if (v - f).abs() > tol * (1.0 + f.abs()) {
                        varies_within = true;
                    }
                    let g = *first_global.get_or_insert(v);
                    if (v - g).abs() > tol * (1.0 + g.abs()) {
                        varies_across = true;
                    }
                }
            }
            match (first_global, varies_within, varies_across) {
                (None, _, _) => {}
                (Some(_), true, _) => spec.dynamic.push(q),
                (Some(_), false, true) => spec.goal.push(q),
                (Some(v), false, false) => spec.constants.push((q, v)),
            }
        }
        spec
    }

    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "dynamic": self.dynamic.iter().map(|q| q.name()).collect::<Vec<_>>(),
            "goal": self.goal.iter().map(|q| q.name()).collect::<Vec<_>>(),
            "constants": self.constants.iter().map(|(q, v)| serde_json::json!([q.name(), v])).collect::<Vec<_>>(),
        })
    }

    pub fn from_json(v: &serde_json::Value) -> Result<StateSpec, String> {
        let names = |k: &str| -> Result<Vec<Quantity>, String> {
            v.get(k)
                .and_then(|a| a.as_array())
                .ok_or(format!("state spec: `{k}` missing"))?
                .iter()
                .map(|x| {
                    x.as_str()
                        .and_then(Quantity::parse)
                        .ok_or(format!("state spec: bad quantity {x}"))
                })
                .collect()
        };
        let constants = v
            .get("constants")
            .and_then(|a| a.as_array())
            .ok_or("state spec: `constants` missing")?
            .iter()
            .map(|c| {
                let q = c.get(0).and_then(|x| x.as_str()).and_then(Quantity::parse);
                let val = c.get(1).and_then(|x| x.as_f64());
                q.zip(val).ok_or(format!("state spec: bad constant {c}"))
            })
            .collect::<Result<_, _>>()?;
        Ok(StateSpec {
            dynamic: names("dynamic")?,
            goal: names("goal")?,
            constants,
        })
    }

    /// The goal inputs of a state (NaN where unknown).
    pub fn goal_vector(&self, layout: &Layout, st: &WorldState) -> Vec<f32> {
        self.goal
            .iter()
            .map(|q| q.read(layout, st).map_or(f32::NAN, |v| v as f32))
            .collect()
    }

    /// The dynamic quantities of a state (NaN where unknown).
    pub fn dynamic_vector(&self, layout: &Layout, st: &WorldState) -> Vec<f32> {
        self.dynamic
            .iter()
            .map(|q| q.read(layout, st).map_or(f32::NAN, |v| v as f32))
            .collect()
    }

    /// A state of `layout` from decoded dynamic quantities, the goal inputs and the constants.
    /// Rotations are re-orthonormalised (Gram–Schmidt on the first two columns); an entity
    /// with a position but no rotation entries gets none; contacts and facts stay unknown.
    pub fn compose(&self, layout: &Layout, dynamic: &[f32], goal: &[f32]) -> WorldState {
        let mut st = WorldState::new(layout);
        let n = layout.len();
        let mut rot: Vec<[f64; 9]> = vec![[f64::NAN; 9]; n];
        let mut set = |q: &Quantity, v: f64, st: &mut WorldState| match q {
            Quantity::Pos { entity, axis } => {
                if let Some(s) = layout.slot(entity) {
                    let p = st.pos[s as usize].get_or_insert(nalgebra::Vector3::zeros());
                    p[*axis] = v;
                }
            }
            Quantity::Rot { entity, index } => {
                if let Some(s) = layout.slot(entity) {
                    rot[s as usize][*index] = v;
                }
            }
            Quantity::Joint { name } => {
                if let Some(j) = layout.joint_slot(name) {
                    st.joints[j as usize] = Some(v);
                }
            }
        };
        for (q, v) in &self.constants {
            set(q, *v, &mut st);
        }
        for (q, v) in self.goal.iter().zip(goal) {
            set(q, *v as f64, &mut st);
        }
        for (q, v) in self.dynamic.iter().zip(dynamic) {
            set(q, *v as f64, &mut st);
        }
        for (s, r) in rot.iter().enumerate() {
            if r.iter().all(|x| x.is_finite()) {
                let m = nalgebra::Matrix3::from_row_slice(r);
                let c0 = m.column(0).normalize();
                let c1 = (m.column(1) - c0 * c0.dot(&m.column(1))).normalize();
                let c2 = c0.cross(&c1);
                let o = nalgebra::Matrix3::from_columns(&[c0, c1, c2]);
                if o.iter().all(|x| x.is_finite()) {
                    st.rot[s] = Some(o);
                }
            }
        }
        st
    }
}

/// Which observations the model's state is made of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputMode {
    /// Encoded images only (the world model proper).
    Images,
    /// True proprioception only (the ceiling that shows what the encoder loses).
    Proprio,
    /// Both, as DINO-WM appends proprioception to its tokens.
    ImagesProprio,
}

impl InputMode {
    pub fn name(self) -> &'static str {
        match self {
            InputMode::Images => "images",
            InputMode::Proprio => "proprio",
            InputMode::ImagesProprio => "images+proprio",
        }
    }
    pub fn from_name(s: &str) -> Option<InputMode> {
        match s {
            "images" => Some(InputMode::Images),
            "proprio" => Some(InputMode::Proprio),
            "images+proprio" => Some(InputMode::ImagesProprio),
            _ => None,
        }
    }
    pub fn uses_images(self) -> bool {
        self != InputMode::Proprio
    }
    pub fn uses_proprio(self) -> bool {
        self != InputMode::Images
    }
}

/// One episode as the trainer reads it.
#[derive(Clone, Debug, Default)]
pub struct EpisodeArrays {
    /// `frames × S`: encoded features then (per the input mode) proprioception.
    pub states: Vec<f32>,
    /// `steps × a` environment actions.
    pub actions: Vec<f32>,
    /// The world states (dropped once quantities are extracted).
    pub world: Vec<WorldState>,
    /// The episode's goal inputs (`StateSpec::goal`, read at frame 0).
    pub goal: Vec<f32>,
    /// `frames × Q`: the dynamic quantities.
    pub quantities: Vec<f32>,
    /// `frames × (hmax + 1) × C`: `labels(s_t, s_{t+h·frameskip})` for `h = 0..=hmax` (head
    /// channels only), NaN where the future is past the episode's end.
    pub labels: Vec<f32>,
}

impl EpisodeArrays {
    pub fn frames(&self, state_dim: usize) -> usize {
        self.states.len() / state_dim.max(1)
    }
    /// The label vector of start `t`, horizon `h` (None past the end).
    pub fn label(&self, t: usize, h: usize, hmax: usize, c: usize) -> Option<&[f32]> {
        let off = (t * (hmax + 1) + h) * c;
        let l = self.labels.get(off..off + c)?;
        (!l.iter().all(|v| v.is_nan()) || c == 0).then_some(l)
    }
}

/// Why data could not be read: the dataset's own errors, or a dataset that does not fit.
#[derive(Debug, Clone, PartialEq)]
pub struct DataError(pub String);

impl std::fmt::Display for DataError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for DataError {}

impl From<DatasetError> for DataError {
    fn from(e: DatasetError) -> Self {
        DataError(e.to_string())
    }
}

/// Opens a dataset and checks that it can train or evaluate a model of `binding`'s scene.
pub fn open_dataset(
    dir: &Path,
    binding: &TaskBinding,
    images: bool,
) -> Result<DatasetReader, DataError> {
    let reader = DatasetReader::open(dir)?;
    let m = reader.meta();
    let json = dir.join("dataset.json");
    if !m.has_states {
        return Err(DataError(format!(
            "`{}`: format evwm.dataset/{} stores no world states, and the labels come from them; \
             collect it again with this evwm (format evwm.dataset/2)",
            json.display(),
            m.version
        )));
    }
    if let Some(scene) = &m.scene {
        let (have, want) = (scene_signature(scene), binding.scene_signature());
        if have != want {
            return Err(DataError(format!(
                "`{}`: the dataset is of scene {}, the spec `{}` describes scene {}",
                json.display(),
                describe_signature(&have),
                binding.problem,
                describe_signature(&want)
            )));
        }
    }
    if images && m.views.is_empty() {
        return Err(DataError(format!(
            "`{}`: the dataset has no images (collect it with --images, or train on \
             proprioception with \"input\": \"proprio\")",
            json.display()
        )));
    }
    if m.steps == 0 {
        return Err(DataError(format!(
            "`{}`: episodes of 0 steps",
            json.display()
        )));
    }
    Ok(reader)
}

/// Reads the frames at `frames_idx` of every `stride`-th episode, as `f32` pixels (for fitting
/// the encoder on a subsample without holding the dataset).
pub fn sample_frames(
    reader: &DatasetReader,
    max_frames: usize,
    views: usize,
    seed: u64,
) -> Result<(Vec<f32>, usize), DataError> {
    let m = reader.meta();
    let total = m.episodes * m.frames();
    let want = max_frames.min(total).max(1);
    let mut rng = crate::rng::Rng::new(seed);
    let mut idx: Vec<usize> = (0..total).collect();
    for i in 0..want {
        let j = i + rng.below(total - i);
        idx.swap(i, j);
    }
    idx.truncate(want);
    idx.sort_unstable();
    let len = frame_len(reader, views)?;
    let mut out = Vec::with_capacity(want * len);
    let mut cur: Option<(usize, Vec<u8>)> = None;
    for &g in &idx {
        let (e, f) = (g / m.frames(), g % m.frames());
        if cur.as_ref().map(|c| c.0) != Some(e) {
            cur = Some((e, episode_images(reader, e, views)?));
        }
        let imgs = &cur
            .as_ref()
            .map(|c| &c.1)
            .ok_or(DataError("unreachable".into()))?;
        out.extend(
            imgs[f * len..(f + 1) * len]
                .iter()
                .map(|&p| p as f32 / 255.0),
        );
    }
    Ok((out, want))
}

/// Values per frame of the first `views` views' images together; more views than the dataset
/// holds is an error naming its `dataset.json`.
pub fn frame_len(reader: &DatasetReader, views: usize) -> Result<usize, DataError> {
    let m = reader.meta();
    if views == 0 || views > m.views.len() {
        return Err(DataError(format!(
            "`{}`: the encoder reads {views} views, the dataset has {}",
            m.dir.join("dataset.json").display(),
            m.views.len()
        )));
    }
    Ok(m.views[..views].iter().map(|v| v.image_len()).sum())
}

/// Episode `e`'s images as the encoder reads them: per frame, the first `views` views' images
/// one after another (view 0 first).
pub fn episode_images(
    reader: &DatasetReader,
    e: usize,
    views: usize,
) -> Result<Vec<u8>, DataError> {
    frame_len(reader, views)?;
    if views == 1 {
        return Ok(reader.images(e, 0)?);
    }
    let m = reader.meta();
    let per = (0..views)
        .map(|v| reader.images(e, v))
        .collect::<Result<Vec<_>, _>>()?;
    let mut out = Vec::with_capacity(per.iter().map(Vec::len).sum());
    for t in 0..m.frames() {
        for (v, im) in per.iter().enumerate() {
            let l = m.views[v].image_len();
            out.extend_from_slice(&im[t * l..(t + 1) * l]);
        }
    }
    Ok(out)
}

/// How the episodes are cut.
#[derive(Clone, Copy, Debug)]
pub struct Cut {
    pub frameskip: usize,
    /// The longest horizon (model steps) labels are computed for.
    pub hmax: usize,
}

/// Reads episodes `range` of a dataset into model states and labels (the world states kept
/// until [`finish_quantities`]).
pub fn read_episodes(
    reader: &DatasetReader,
    binding: &TaskBinding,
    encoder: Option<&LinearEncoder>,
    mode: InputMode,
    cut: Cut,
    range: std::ops::Range<usize>,
    on_episode: &mut dyn FnMut(usize),
) -> Result<Vec<EpisodeArrays>, DataError> {
    let m = reader.meta();
    let v = &binding.verifier;
    let channels = head_channels(v);
    let schema = v.schema();
    let keep: Vec<usize> = schema
        .channels
        .iter()
        .enumerate()
        .filter(|(_, c)| c.group != Group::U)
        .map(|(i, _)| i)
        .collect();
    let c = channels.len();
    let mut out = Vec::with_capacity(range.len());
    for e in range {
        let frames: Vec<Frame> = reader.frames(e)?;
        let world: Vec<WorldState> = frames.iter().map(|f| v.state(f)).collect();
        let n = world.len();
        let mut states = Vec::new();
        let z = if mode.uses_images() {
            let enc = encoder.ok_or_else(|| DataError("an image model needs an encoder".into()))?;
            // the encoder reads as many views as its input holds images of the first one
            let views = (enc.input_dim() / m.views[0].image_len().max(1)).max(1);
            let img = episode_images(reader, e, views)?;
            if img.len() != n * enc.input_dim() {
                return Err(DataError(format!(
                    "`{}`: images of {} values, the model's encoder reads {}",
                    m.views[0].file.display(),
                    img.len() / n.max(1),
                    enc.input_dim()
                )));
            }
            enc.encode_batch_u8(&img, n)
        } else {
            Vec::new()
        };
        let p = if mode.uses_proprio() {
            reader.proprio(e)?
        } else {
            Vec::new()
        };
        let (d, pd) = (z.len() / n, p.len() / n);
        for t in 0..n {
            states.extend_from_slice(&z[t * d..(t + 1) * d]);
            states.extend_from_slice(&p[t * pd..(t + 1) * pd]);
        }
        // labels for h = 0..=hmax
        let hm = cut.hmax;
        let mut labels = vec![f32::NAN; n * (hm + 1) * c];
        for t in 0..n {
            let futs: Vec<WorldState> = (0..=hm)
                .map(|h| t + h * cut.frameskip)
                .take_while(|&f| f < n)
                .map(|f| world[f].clone())
                .collect();
            let batch = evwm_stdlib::batch::StateBatch::from_states(v.layout(), &futs);
            let ev = v.labels_batch(&world[t], &batch);
            for h in 0..futs.len() {
                for (k, &ch) in keep.iter().enumerate() {
                    labels[(t * (hm + 1) + h) * c + k] = ev.get(ch, h) as f32;
                }
            }
        }
        out.push(EpisodeArrays {
            states,
            actions: reader.actions(e)?,
            world,
            labels,
            ..EpisodeArrays::default()
        });
        on_episode(e);
    }
    Ok(out)
}

/// Extracts the goal inputs and dynamic quantities, dropping the world states.
pub fn finish_quantities(eps: &mut [EpisodeArrays], spec: &StateSpec, layout: &Layout) {
    for ep in eps {
        ep.goal = ep
            .world
            .first()
            .map(|s| spec.goal_vector(layout, s))
            .unwrap_or_else(|| vec![f32::NAN; spec.goal.len()]);
        ep.quantities = ep
            .world
            .iter()
            .flat_map(|s| spec.dynamic_vector(layout, s))
            .collect();
        ep.world = Vec::new();
    }
}

/// Model step `j`'s action from frame `t`: environment actions `t + j·F .. t + (j+1)·F`
/// concatenated (zeros past the episode's end).
pub fn model_action(
    actions: &[f32],
    a: usize,
    t: usize,
    j: usize,
    frameskip: usize,
    out: &mut Vec<f32>,
) {
    for s in 0..frameskip {
        let i = t + j * frameskip + s;
        match actions.get(i * a..(i + 1) * a) {
            Some(x) => out.extend_from_slice(x),
            None => out.extend(std::iter::repeat_n(0.0, a)),
        }
    }
}
