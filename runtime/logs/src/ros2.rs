//! ROS 2 bags (MCAP, `ros2` profile, CDR messages) as evwm records.
//!
//! Read: `tf2_msgs/msg/TFMessage` (on `/tf`, and `/tf_static`, whose transforms hold for the
//! whole log) and `sensor_msgs/msg/JointState` (any topic), recognised by their schema names.
//! A [`Ros2Scene`] (JSON) maps the spec's entities to tf frame ids and evwm joint names to ROS
//! joint names, and carries the `evwm.scene/1` scene (kinds, site sizes, joints). Frames are
//! formed on a [`Clock`]: after each message on a topic, or at a fixed rate; each frame holds the
//! latest value of every input. Every mapped entity's pose is its tf frame composed through the
//! tf tree up to the world frame (absent, so unknown, when the chain does not reach it).
//! Contacts are not in such logs: they stay unknown. Times are seconds since the first message's
//! log time.
//!
//! The CDR decoder is written here for exactly these two messages (little- and big-endian
//! plain CDR, alignment relative to the 4-byte encapsulation header) and tested against bags
//! written by Python's `mcap-ros2-support` (`tests/data/ros2/`). Nothing here panics on bad
//! input: malformed messages end the stream with a [`LogError`] naming the byte offset.

use crate::geometry::isometry;
use crate::log::{LogError, MAX_RECORD};
use evwm_stdlib::state::{Frame, Pose, Record, Scene};
use nalgebra::Isometry3;
use std::cell::Cell;
use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet, VecDeque};
use std::io::{BufReader, Read};
use std::path::Path;
use std::rc::Rc;

pub const TF_SCHEMA: &str = "tf2_msgs/msg/TFMessage";
pub const JOINT_STATE_SCHEMA: &str = "sensor_msgs/msg/JointState";
pub const TF_STATIC_TOPIC: &str = "/tf_static";

/// The scene file of a ROS 2 log.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Ros2Scene {
    /// The tf frame that is evwm's world frame.
    #[serde(default = "default_world")]
    pub world_frame: String,
    /// Entity name (as the spec spells it) → tf frame id.
    #[serde(default)]
    pub frames: BTreeMap<String, String>,
    /// evwm joint name (as the scene's `joints` lists it) → ROS joint name.
    #[serde(default)]
    pub joints: BTreeMap<String, String>,
    /// What each entity is (`evwm.scene/1`).
    pub scene: Scene,
    /// Shapes for `--contacts-from-geometry`, in each entity's frame, centred at its origin:
    /// `{"box": [hx, hy, hz]}` or `{"sphere": r}`.
    #[serde(default)]
    pub shapes: BTreeMap<String, crate::geometry::Shape>,
    /// Shapes closer than this (metres) are in contact.
    #[serde(default = "default_tolerance")]
    pub contact_tolerance: f64,
}

fn default_tolerance() -> f64 {
    0.005
}

fn default_world() -> String {
    "world".into()
}

/// The keys of a scene file, and of a shape.
pub const SCENE_KEYS: &[&str] = &[
    "world_frame",
    "frames",
    "joints",
    "scene",
    "shapes",
    "contact_tolerance",
];
const SHAPE_KEYS: &[&str] = &["box", "sphere"];

/// `unknown key `frmaes` (did you mean `frames`?)`, or the known keys when none is close.
fn unknown_key(place: &str, key: &str, known: &[&str]) -> String {
    match evwm_compiler::diag::suggest(key, known.iter().copied()) {
        Some(k) => format!("unknown key `{key}`{place} (did you mean `{k}`?)"),
        None => format!(
            "unknown key `{key}`{place} (the keys are {})",
            known
                .iter()
                .map(|k| format!("`{k}`"))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

impl Ros2Scene {
    /// Parse a scene file. A key the format does not have (at the top level or in a shape)
    /// is an error naming it and the nearest known key: a misspelt `frames` or `shapes` would
    /// otherwise be ignored and leave every atom unknown or every contact absent.
    pub fn from_json(text: &str) -> Result<Ros2Scene, String> {
        let bad = |e: serde_json::Error| format!("bad ROS 2 scene file: {e}");
        let v: serde_json::Value = serde_json::from_str(text).map_err(bad)?;
        if let Some(top) = v.as_object() {
            for k in top.keys() {
                if !SCENE_KEYS.contains(&k.as_str()) {
                    return Err(format!(
                        "bad ROS 2 scene file: {}",
                        unknown_key("", k, SCENE_KEYS)
                    ));
                }
            }
            if let Some(shapes) = top.get("shapes").and_then(|s| s.as_object()) {
                for (entity, shape) in shapes {
                    for k in shape.as_object().into_iter().flat_map(|o| o.keys()) {
                        if !SHAPE_KEYS.contains(&k.as_str()) {
                            let place = format!(" in the shape of `{entity}`");
                            return Err(format!(
                                "bad ROS 2 scene file: {}",
                                unknown_key(&place, k, SHAPE_KEYS)
                            ));
                        }
                    }
                }
            }
        }
        serde_json::from_str(text).map_err(bad)
    }
}

/// When frames are formed.
#[derive(Clone, Debug, PartialEq)]
pub enum Clock {
    /// After every message on this topic.
    Topic(String),
    /// At t = 0, 1/hz, 2/hz, ... up to the last message.
    Rate(f64),
}

/// A rigid transform (child frame to parent frame).
pub type Transform = Isometry3<f64>;

/// One `geometry_msgs/TransformStamped`.
#[derive(Clone, Debug, PartialEq)]
pub struct StampedTransform {
    pub parent: String,
    pub child: String,
    pub transform: Transform,
}

/// A plain-CDR reader over one message's bytes.
struct Cdr<'a> {
    data: &'a [u8],
    pos: usize,
    little: bool,
}

impl<'a> Cdr<'a> {
    fn new(data: &'a [u8]) -> Result<Self, String> {
        if data.len() < 4 {
            return Err("CDR message shorter than its 4-byte header".into());
        }
        let little = match data[1] {
            0 => false,
            1 => true,
            k => return Err(format!("unsupported CDR encapsulation kind {k}")),
        };
        Ok(Cdr {
            data: &data[4..],
            pos: 0,
            little,
        })
    }
    fn take(&mut self, n: usize, align: usize) -> Result<&'a [u8], String> {
        let start = self.pos.div_ceil(align) * align;
        let end = start
            .checked_add(n)
            .filter(|&e| e <= self.data.len())
            .ok_or("CDR message ends early")?;
        self.pos = end;
        Ok(&self.data[start..end])
    }
    fn u32(&mut self) -> Result<u32, String> {
        let b: [u8; 4] = self.take(4, 4)?.try_into().map_err(|_| "CDR")?;
        Ok(if self.little {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }
    fn f64(&mut self) -> Result<f64, String> {
        let b: [u8; 8] = self.take(8, 8)?.try_into().map_err(|_| "CDR")?;
        Ok(if self.little {
            f64::from_le_bytes(b)
        } else {
            f64::from_be_bytes(b)
        })
    }
    fn count(&mut self, elem: usize) -> Result<usize, String> {
        let n = self.u32()? as usize;
        // Each element needs at least `elem` bytes: refuse counts the message cannot hold.
        if n.saturating_mul(elem) > self.data.len() {
            return Err(format!(
                "CDR sequence of {n} elements is longer than the message"
            ));
        }
        Ok(n)
    }
    fn string(&mut self) -> Result<String, String> {
        let n = self.count(1)?;
        let b = self.take(n, 1)?;
        let b = b.strip_suffix(&[0]).unwrap_or(b);
        String::from_utf8(b.to_vec()).map_err(|_| "CDR string is not UTF-8".to_string())
    }
    fn header(&mut self) -> Result<String, String> {
        self.u32()?; // stamp.sec
        self.u32()?; // stamp.nanosec
        self.string()
    }
}

fn frame_id(s: String) -> String {
    match s.strip_prefix('/') {
        Some(t) => t.to_string(),
        None => s,
    }
}

/// Decode a `tf2_msgs/msg/TFMessage`.
pub fn decode_tf(data: &[u8]) -> Result<Vec<StampedTransform>, String> {
    let mut c = Cdr::new(data)?;
    let n = c.count(4)?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let parent = frame_id(c.header()?);
        let child = frame_id(c.string()?);
        let t = [c.f64()?, c.f64()?, c.f64()?];
        let (x, y, z, w) = (c.f64()?, c.f64()?, c.f64()?, c.f64()?);
        let norm = (w * w + x * x + y * y + z * z).sqrt();
        if !(norm.is_finite() && norm > 0.0) || t.iter().any(|v| !v.is_finite()) {
            return Err(format!("transform {parent} -> {child} is not finite"));
        }
        out.push(StampedTransform {
            parent,
            child,
            transform: isometry(t, [w / norm, x / norm, y / norm, z / norm]),
        });
    }
    Ok(out)
}

/// Decode a `sensor_msgs/msg/JointState` into (name, position) pairs.
pub fn decode_joint_state(data: &[u8]) -> Result<Vec<(String, f64)>, String> {
    let mut c = Cdr::new(data)?;
    c.header()?;
    let n = c.count(4)?;
    let names = (0..n).map(|_| c.string()).collect::<Result<Vec<_>, _>>()?;
    let m = c.count(8)?;
    let pos = (0..m).map(|_| c.f64()).collect::<Result<Vec<_>, _>>()?;
    Ok(names.into_iter().zip(pos).collect())
}

struct Counting<R> {
    inner: R,
    count: Rc<Cell<u64>>,
}

impl<R: Read> Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.count.set(self.count.get() + n as u64);
        Ok(n)
    }
}

/// A streaming reader of a ROS 2 bag as evwm records: the scene, then frames.
pub struct Ros2Reader {
    reader: Box<mcap::io::MessageReader<Counting<Box<dyn Read>>>>,
    consumed: Rc<Cell<u64>>,
    scene: Option<Scene>,
    frames: Vec<(String, String)>,
    joints: Vec<(String, String)>,
    world: String,
    clock: Clock,
    tf: HashMap<String, (String, Transform)>,
    tf_static: HashMap<String, (String, Transform)>,
    joint_values: HashMap<String, f64>,
    t0: Option<u64>,
    last_t: f64,
    ticks: u64,
    emitted: usize,
    pending: VecDeque<Frame>,
    /// `--contacts-from-geometry`: the shaped entities and the tolerance.
    shapes: Option<(Vec<(String, crate::geometry::Shape)>, f64)>,
    /// An error found while frames were still pending: delivered after them.
    error: Option<LogError>,
    done: bool,
    /// Every topic with a message so far.
    topics: BTreeSet<String>,
    /// Every tf frame id published as a child so far (on `/tf` or `/tf_static`).
    published: HashSet<String>,
}

impl Ros2Reader {
    /// A reader of `source`. A rate clock must be positive and at most 1 MHz (the CLI checks;
    /// here an invalid rate is taken as 1 Hz rather than looping).
    pub fn new(source: impl Read + 'static, scene: &Ros2Scene, clock: Clock) -> Self {
        let clock = match clock {
            Clock::Rate(hz) if !(hz.is_finite() && hz > 0.0 && hz <= 1e6) => Clock::Rate(1.0),
            c => c,
        };
        let consumed = Rc::new(Cell::new(0));
        let opts =
            mcap::sans_io::LinearReaderOptions::default().with_record_length_limit(MAX_RECORD);
        let reader = mcap::io::MessageReader::new_with_options(
            Counting {
                inner: Box::new(BufReader::with_capacity(1 << 16, source)) as Box<dyn Read>,
                count: consumed.clone(),
            },
            opts,
        );
        Ros2Reader {
            reader: Box::new(reader),
            consumed,
            scene: Some(scene.scene.clone()),
            frames: scene
                .frames
                .iter()
                .map(|(e, f)| (e.clone(), frame_id(f.clone())))
                .collect(),
            joints: scene
                .joints
                .iter()
                .map(|(a, b)| (a.clone(), b.clone()))
                .collect(),
            world: frame_id(scene.world_frame.clone()),
            clock,
            tf: HashMap::new(),
            tf_static: HashMap::new(),
            joint_values: HashMap::new(),
            t0: None,
            last_t: 0.0,
            ticks: 0,
            emitted: 0,
            pending: VecDeque::new(),
            shapes: None,
            error: None,
            done: false,
            topics: BTreeSet::new(),
            published: HashSet::new(),
        }
    }

    /// The mapped entities whose tf frame id the bag has not published (so far: call it after
    /// the last record), with that id; the world frame counts as published.
    pub fn unpublished(&self) -> Vec<(String, String)> {
        self.frames
            .iter()
            .filter(|(_, id)| *id != self.world && !self.published.contains(id))
            .cloned()
            .collect()
    }

    /// Decide contacts from the scene's shapes: every pair of shaped entities is in contact
    /// iff their shapes, each grown by half the tolerance, overlap; entities without a shape
    /// are never in contact. A frame where some shaped entity has no pose keeps contacts
    /// unknown.
    pub fn with_contacts_from_geometry(mut self, scene: &Ros2Scene) -> Self {
        self.shapes = Some((
            scene.shapes.iter().map(|(e, s)| (e.clone(), *s)).collect(),
            scene.contact_tolerance,
        ));
        self
    }

    pub fn open(path: &Path, scene: &Ros2Scene, clock: Clock) -> Result<Self, LogError> {
        let f = std::fs::File::open(path).map_err(|e| LogError {
            offset: 0,
            frames_read: 0,
            message: format!("cannot open {}: {e}", path.display()),
        })?;
        if f.metadata().is_ok_and(|m| m.len() == 0) {
            return Err(LogError {
                offset: 0,
                frames_read: 0,
                message: "the log is empty (0 bytes)".into(),
            });
        }
        Ok(Ros2Reader::new(f, scene, clock))
    }

    /// The world pose of a tf frame, composed through the tree (`None` if it does not reach
    /// the world frame within 64 links).
    pub fn world_pose(&self, frame: &str) -> Option<Transform> {
        let mut chain = Vec::new();
        let mut cur = frame;
        for _ in 0..64 {
            if cur == self.world {
                return Some(
                    chain
                        .iter()
                        .rev()
                        .fold(Transform::identity(), |t, link| t * link),
                );
            }
            let (parent, t) = self.tf.get(cur).or_else(|| self.tf_static.get(cur))?;
            chain.push(*t);
            cur = parent;
        }
        None
    }

    fn frame_at(&mut self, t: f64) -> Frame {
        let mut f = Frame::new(t);
        f.frame = Some(self.emitted as u64);
        for (entity, id) in &self.frames {
            if let Some(p) = self.world_pose(id) {
                let (t, q) = (p.translation.vector, p.rotation.quaternion());
                f.poses.insert(
                    entity.clone(),
                    Pose {
                        pos: [t.x, t.y, t.z],
                        quat_wxyz: Some([q.w, q.i, q.j, q.k]),
                        rot: None,
                    },
                );
            }
        }
        for (evwm, ros) in &self.joints {
            if let Some(&q) = self.joint_values.get(ros) {
                f.joints.insert(evwm.clone(), q);
            }
        }
        if let Some((shapes, tol)) = &self.shapes {
            let placed: Option<Vec<(&String, crate::geometry::Placed)>> = shapes
                .iter()
                .map(|(e, shape)| {
                    let p = f.poses.get(e)?;
                    Some((
                        e,
                        crate::geometry::Placed {
                            shape: *shape,
                            pose: isometry(p.pos, p.quat_wxyz?),
                        },
                    ))
                })
                .collect();
            f.contacts = placed.map(|placed| {
                let mut pairs = Vec::new();
                for (i, (a, pa)) in placed.iter().enumerate() {
                    for (b, pb) in &placed[i + 1..] {
                        if crate::geometry::in_contact(pa, pb, *tol) {
                            pairs.push([(*a).clone(), (*b).clone()]);
                        }
                    }
                }
                pairs
            });
        }
        self.emitted += 1;
        f
    }

    /// End the stream with an error, after the frames already formed.
    fn fail(&mut self, message: String) -> Option<Result<Record, LogError>> {
        self.done = true;
        self.error = Some(LogError {
            offset: self.consumed.get(),
            frames_read: self.emitted,
            message,
        });
        self.next()
    }

    fn tick_time(&self, k: u64) -> f64 {
        match self.clock {
            Clock::Rate(hz) => k as f64 / hz,
            Clock::Topic(_) => f64::INFINITY,
        }
    }
}

impl Iterator for Ros2Reader {
    type Item = Result<Record, LogError>;
    fn next(&mut self) -> Option<Self::Item> {
        if let Some(s) = self.scene.take() {
            return Some(Ok(Record::Scene(s)));
        }
        loop {
            if let Some(f) = self.pending.pop_front() {
                return Some(Ok(Record::Frame(f)));
            }
            if let Some(e) = self.error.take() {
                return Some(Err(e));
            }
            if self.done {
                return None;
            }
            let msg = match self.reader.next() {
                None => {
                    self.done = true;
                    if let Clock::Topic(topic) = &self.clock {
                        if !self.topics.contains(topic) {
                            let has = if self.topics.is_empty() {
                                "it has no messages".to_string()
                            } else {
                                let t: Vec<&str> = self.topics.iter().map(|t| t.as_str()).collect();
                                format!("its topics are {}", t.join(", "))
                            };
                            self.error = Some(LogError {
                                offset: self.consumed.get(),
                                frames_read: self.emitted,
                                message: format!(
                                    "--clock {topic}: the bag has no messages on `{topic}`; {has}"
                                ),
                            });
                        }
                    }
                    // Rate clock: the ticks up to the last message see everything.
                    if self.t0.is_some() {
                        while self.tick_time(self.ticks) <= self.last_t + 1e-9 {
                            let t = self.tick_time(self.ticks);
                            let f = self.frame_at(t);
                            self.pending.push_back(f);
                            self.ticks += 1;
                        }
                    }
                    continue;
                }
                Some(Err(e)) => return self.fail(format!("corrupt or truncated MCAP: {e}")),
                Some(Ok(m)) => m,
            };
            if !self.topics.contains(&msg.channel.topic) {
                self.topics.insert(msg.channel.topic.clone());
            }
            let Some(schema) = msg.channel.schema.as_ref() else {
                continue;
            };
            let is_tf = schema.name == TF_SCHEMA;
            let is_js = schema.name == JOINT_STATE_SCHEMA;
            let t0 = *self.t0.get_or_insert(msg.log_time);
            let t = msg.log_time.saturating_sub(t0) as f64 / 1e9;
            // Rate clock: ticks before this message see the state before it.
            while self.tick_time(self.ticks) < t - 1e-9 {
                let tt = self.tick_time(self.ticks);
                let f = self.frame_at(tt);
                self.pending.push_back(f);
                self.ticks += 1;
            }
            self.last_t = self.last_t.max(t);
            if (is_tf || is_js) && msg.channel.message_encoding != "cdr" {
                return self.fail(format!(
                    "channel {} has message encoding `{}`; ROS 2 messages are `cdr`",
                    msg.channel.topic, msg.channel.message_encoding
                ));
            }
            if is_tf {
                let tfs = match decode_tf(&msg.data) {
                    Ok(t) => t,
                    Err(e) => {
                        return self.fail(format!(
                            "message {} on {}: {e}",
                            msg.sequence, msg.channel.topic
                        ))
                    }
                };
                let map = if msg.channel.topic == TF_STATIC_TOPIC {
                    &mut self.tf_static
                } else {
                    &mut self.tf
                };
                for s in tfs {
                    if !self.published.contains(&s.child) {
                        self.published.insert(s.child.clone());
                    }
                    map.insert(s.child, (s.parent, s.transform));
                }
            } else if is_js {
                match decode_joint_state(&msg.data) {
                    Ok(js) => self.joint_values.extend(js),
                    Err(e) => {
                        return self.fail(format!(
                            "message {} on {}: {e}",
                            msg.sequence, msg.channel.topic
                        ))
                    }
                }
            }
            if let Clock::Topic(topic) = &self.clock {
                if msg.channel.topic == *topic {
                    let f = self.frame_at(t);
                    self.pending.push_back(f);
                }
            }
        }
    }
}
