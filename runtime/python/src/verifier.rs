//! `Verifier` (event schema, labeler, score terms, batched scoring from NumPy) and `State`.

use crate::convert::{floats, py_to_json, vector, Floats, Slice};
use evwm_stdlib::state::{Frame, Pose, Scene};
use evwm_verify::world::{ContactSet, JointSlot, Slot, WorldState};
use evwm_verify::{EventBatch, Registers, Score, StateBatch, Truth};
use nalgebra::{Matrix3, Vector3};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};
use serde_json::Value;
use std::collections::hash_map::DefaultHasher;
use std::collections::HashMap;
use std::hash::{Hash, Hasher};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// Every state gets an id: the batch template cache is keyed by the base state's.
static NEXT_STATE: AtomicU64 = AtomicU64::new(1);

/// The slot and joint names of a verifier's layout, shared with its states.
pub struct Names {
    pub entities: Vec<String>,
    pub joints: Vec<String>,
    /// A hash of both lists: states are accepted by any verifier of the same layout.
    pub fingerprint: u64,
    slot: HashMap<String, Slot>,
    joint: HashMap<String, JointSlot>,
}

impl Names {
    fn new(v: &evwm_verify::Verifier) -> Names {
        let entities: Vec<String> = v
            .layout()
            .entities()
            .iter()
            .map(|e| e.name.clone())
            .collect();
        let joints = v.layout().joint_names().to_vec();
        let mut h = DefaultHasher::new();
        entities.hash(&mut h);
        joints.hash(&mut h);
        Names {
            slot: entities
                .iter()
                .enumerate()
                .map(|(i, n)| (n.clone(), i as Slot))
                .collect(),
            joint: joints
                .iter()
                .enumerate()
                .map(|(i, n)| (n.clone(), i as JointSlot))
                .collect(),
            fingerprint: h.finish(),
            entities,
            joints,
        }
    }
    fn slot(&self, name: &str, what: &str) -> PyResult<Slot> {
        self.slot.get(name).copied().ok_or_else(|| {
            PyValueError::new_err(format!(
                "{what}: `{name}` is not an entity of this verifier (see Verifier.entities)"
            ))
        })
    }
    fn joint(&self, name: &str, what: &str) -> PyResult<JointSlot> {
        self.joint.get(name).copied().ok_or_else(|| {
            PyValueError::new_err(format!(
                "{what}: `{name}` is not a joint of this verifier (see Verifier.joints)"
            ))
        })
    }
}

/// One world state in a verifier's layout (positions, orientations, joints, contacts, facts),
/// made by ``Verifier.state(frame)``. Immutable.
#[pyclass(frozen, module = "evwm")]
pub struct State {
    pub st: WorldState,
    pub names: Arc<Names>,
    pub id: u64,
}

fn nan_array<'py>(py: Python<'py>, v: Vec<f64>, shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, v).reshape(shape)?.into_any())
}

#[pymethods]
impl State {
    /// Seconds since the start of the episode.
    #[getter]
    fn t(&self) -> f64 {
        self.st.t
    }
    /// World positions, shape ``(E, 3)`` in ``Verifier.entities`` order; NaN where unknown.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let mut v = Vec::with_capacity(self.st.pos.len() * 3);
        for p in &self.st.pos {
            match p {
                Some(p) => v.extend_from_slice(&[p.x, p.y, p.z]),
                None => v.extend_from_slice(&[f64::NAN; 3]),
            }
        }
        nan_array(py, v, &[self.st.pos.len(), 3])
    }
    /// Orientation matrices (frame to world, row-major), shape ``(E, 3, 3)``; NaN where unknown.
    #[getter]
    fn orientations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let mut v = Vec::with_capacity(self.st.rot.len() * 9);
        for r in &self.st.rot {
            match r {
                Some(r) => {
                    for row in 0..3 {
                        for col in 0..3 {
                            v.push(r[(row, col)]);
                        }
                    }
                }
                None => v.extend_from_slice(&[f64::NAN; 9]),
            }
        }
        nan_array(py, v, &[self.st.rot.len(), 3, 3])
    }
    /// Joint positions, shape ``(J,)`` in ``Verifier.joints`` order; NaN where unknown.
    #[getter]
    fn joints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v: Vec<f64> = self
            .st
            .joints
            .iter()
            .map(|q| q.unwrap_or(f64::NAN))
            .collect();
        let n = v.len();
        nan_array(py, v, &[n])
    }
    /// The pairs of entities in contact, or ``None`` when contacts were not recorded.
    #[getter]
    fn contacts(&self) -> Option<Vec<(String, String)>> {
        self.st.contacts.as_ref()?;
        let e = &self.names.entities;
        let mut out = Vec::new();
        for a in 0..e.len() {
            for b in a..e.len() {
                if self.st.in_contact(a as Slot, b as Slot) == Some(true) {
                    out.push((e[a].clone(), e[b].clone()));
                }
            }
        }
        Some(out)
    }
    /// One entity's position as a ``(3,)`` array, or ``None`` when unknown.
    fn position<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Option<Bound<'py, PyAny>>> {
        let s = self.names.slot(name, "name")?;
        match self.st.position(s) {
            Some(p) => Ok(Some(nan_array(py, vec![p.x, p.y, p.z], &[3])?)),
            None => Ok(None),
        }
    }
    fn __repr__(&self) -> String {
        let known = self.st.pos.iter().filter(|p| p.is_some()).count();
        format!(
            "<State t={} ({known}/{} positions known, contacts {})>",
            self.st.t,
            self.st.pos.len(),
            if self.st.contacts.is_some() {
                "recorded"
            } else {
                "unknown"
            }
        )
    }
}

/// A scene argument: a dict (or its JSON text) in the `evwm.scene/1` shape; `type` and
/// `schema` may be left out.
pub fn read_scene(obj: &Bound<'_, PyAny>) -> PyResult<Scene> {
    let mut v = json_arg(obj, "scene")?;
    if let Value::Object(m) = &mut v {
        m.entry("type").or_insert_with(|| Value::from("scene"));
        m.entry("schema")
            .or_insert_with(|| Value::from("evwm.scene/1"));
    }
    serde_json::from_value(v).map_err(|e| PyValueError::new_err(format!("scene: {e}")))
}

/// A frame argument: a dict (or its JSON text) in the `evwm.frame/1` shape; `type` and `t` may
/// be left out (`t` is then 0).
pub fn read_frame(obj: &Bound<'_, PyAny>) -> PyResult<Frame> {
    let mut v = json_arg(obj, "frame")?;
    if let Value::Object(m) = &mut v {
        m.entry("type").or_insert_with(|| Value::from("frame"));
        m.entry("t").or_insert_with(|| Value::from(0.0));
    }
    serde_json::from_value(v).map_err(|e| PyValueError::new_err(format!("frame: {e}")))
}

fn json_arg(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Value> {
    if let Ok(s) = obj.cast::<PyString>() {
        return serde_json::from_str(&s.to_cow()?)
            .map_err(|e| PyValueError::new_err(format!("{what}: not valid JSON: {e}")));
    }
    py_to_json(obj, what)
}

/// Buffers one batched call uses, kept between calls: the candidate batch (built from the base
/// state once per base, size and set of overridden contact pairs; later calls restore only what
/// the previous call wrote), the program's registers and the event batch.
#[derive(Default)]
struct Work {
    key: Option<Key>,
    /// The base state with the overridden contact pairs removed (every call writes each of
    /// them on every lane, set or cleared).
    base: Option<WorldState>,
    batch: Option<StateBatch>,
    dirty_pos: Vec<Slot>,
    dirty_rot: Vec<Slot>,
    dirty_joints: Vec<JointSlot>,
    regs: Registers,
    ev: EventBatch,
    scores: Vec<Score>,
}

#[derive(Clone, PartialEq)]
struct Key {
    base: u64,
    n: usize,
    pairs: Option<Vec<(Slot, Slot)>>,
}

/// Parsed `score_batch` arrays, as plain slices (they cross `Python::detach`).
struct Overrides<'a> {
    n: usize,
    pos: Option<(Slice<'a>, Vec<Slot>)>,
    /// `true`: quaternions (w, x, y, z), else row-major matrices.
    rot: Option<(Slice<'a>, Vec<Slot>, bool)>,
    joints: Option<(Slice<'a>, Vec<JointSlot>)>,
    contacts: Option<(Slice<'a>, Vec<(Slot, Slot)>)>,
}

/// The compiled verifier of one spec in one scene: the event schema, the labeler
/// ``labels(s0, st)``, the score terms ``score(events)`` and batched scoring of candidate
/// states from NumPy arrays. Safe to share between threads; scoring releases the GIL.
#[pyclass(frozen, module = "evwm")]
pub struct Verifier {
    v: evwm_verify::Verifier,
    names: Arc<Names>,
    pool: Mutex<Vec<Work>>,
}

impl Verifier {
    pub fn new(v: evwm_verify::Verifier) -> Verifier {
        Verifier {
            names: Arc::new(Names::new(&v)),
            v,
            pool: Mutex::new(Vec::new()),
        }
    }

    fn own<'a>(&self, s: &'a Bound<'_, State>, what: &str) -> PyResult<&'a State> {
        let st = s.get();
        if st.names.fingerprint != self.names.fingerprint {
            return Err(PyValueError::new_err(format!(
                "{what} is a state of another layout (make it with this verifier's state())"
            )));
        }
        Ok(st)
    }

    fn scores_dict<'py>(
        &self,
        py: Python<'py>,
        scores: &[Score],
        events: Option<Vec<f64>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let col = |f: fn(&Score) -> f64| PyArray1::from_vec(py, scores.iter().map(f).collect());
        d.set_item("total", col(|s| s.total))?;
        d.set_item("task", col(|s| s.task))?;
        d.set_item("semantic", col(|s| s.semantic))?;
        d.set_item("physical", col(|s| s.physical))?;
        d.set_item("uncertainty", col(|s| s.uncertainty))?;
        if let Some(ev) = events {
            let c = self.v.schema().len();
            d.set_item(
                "events",
                PyArray1::from_vec(py, ev).reshape([scores.len(), c])?,
            )?;
        }
        Ok(d)
    }

    /// Take a workspace whose batch holds `base` with `ov` written over it.
    fn prepare(&self, base: &State, ov: &Overrides) -> Work {
        let mut work = self
            .pool
            .lock()
            .ok()
            .and_then(|mut p| p.pop())
            .unwrap_or_default();
        let n = ov.n;
        let key = Key {
            base: base.id,
            n,
            pairs: ov.contacts.as_ref().map(|(_, p)| p.clone()),
        };
        match (&work.key, work.base.as_ref(), work.batch.as_mut()) {
            (Some(k), Some(b), Some(batch)) if *k == key => {
                // Restore what the previous call wrote and this one does not overwrite (`apply`
                // writes every lane of each slot and joint it is given).
                let none: &[Slot] = &[];
                let pos_now = ov.pos.as_ref().map_or(none, |(_, s)| s);
                let rot_now = ov.rot.as_ref().map_or(none, |(_, s, _)| s);
                let joints_now = ov.joints.as_ref().map_or(none, |(_, j)| j);
                for &s in work.dirty_pos.iter().filter(|s| !pos_now.contains(s)) {
                    for i in 0..n {
                        match b.position(s) {
                            Some(p) => batch.set_position(i, s, p),
                            None => batch.clear_position(i, s),
                        }
                    }
                }
                for &s in work.dirty_rot.iter().filter(|s| !rot_now.contains(s)) {
                    for i in 0..n {
                        batch.set_rotation(i, s, b.rotation(s));
                    }
                }
                for &j in work.dirty_joints.iter().filter(|j| !joints_now.contains(j)) {
                    for i in 0..n {
                        batch.set_joint(i, j, b.joint(j));
                    }
                }
            }
            _ => {
                let slots = self.names.entities.len();
                let b = base_for(&base.st, key.pairs.as_deref(), slots);
                let mut batch = self.v.new_batch(n);
                for i in 0..n {
                    batch.set_state(i, &b);
                }
                work.batch = Some(batch);
                work.base = Some(b);
                work.key = Some(key);
            }
        }
        let batch = work.batch.as_mut().expect("set above");
        apply(batch, ov);
        work.dirty_pos = ov.pos.as_ref().map(|(_, s)| s.clone()).unwrap_or_default();
        work.dirty_rot = ov
            .rot
            .as_ref()
            .map(|(_, s, _)| s.clone())
            .unwrap_or_default();
        work.dirty_joints = ov
            .joints
            .as_ref()
            .map(|(_, j)| j.clone())
            .unwrap_or_default();
        work
    }

    fn give_back(&self, work: Work) {
        if let Ok(mut p) = self.pool.lock() {
            p.push(work);
        }
    }

    /// Label and score the candidates (no Python objects touched: runs without the GIL).
    fn run_batch(
        &self,
        s0: &WorldState,
        base: &State,
        ov: &Overrides,
        want_events: bool,
    ) -> (Vec<Score>, Option<Vec<f64>>) {
        let mut work = self.prepare(base, ov);
        let Work {
            batch,
            regs,
            ev,
            scores,
            ..
        } = &mut work;
        let batch = batch.as_ref().expect("prepared");
        self.v.score_batch_into(s0, batch, regs, ev, scores);
        let out = scores.clone();
        let events = want_events.then(|| lanes_major(ev));
        self.give_back(work);
        (out, events)
    }

    /// The goal's verdict (1, 0, or 0.5 unknown) and margin on every candidate: the program
    /// alone, without the labeler's other channels.
    fn run_goal(&self, s0: &WorldState, base: &State, ov: &Overrides) -> (Vec<f64>, Vec<f64>) {
        let mut work = self.prepare(base, ov);
        let Work { batch, regs, .. } = &mut work;
        let batch = batch.as_ref().expect("prepared");
        let program = self.v.program();
        program.eval_batch(
            batch,
            self.v.profile(),
            Some((s0, self.v.thresholds())),
            regs,
        );
        let goal = program.program().outputs[0].reg;
        let values = regs
            .truth(goal)
            .iter()
            .map(|t| match t {
                Truth::True => 1.0,
                Truth::False => 0.0,
                Truth::Unknown => 0.5,
            })
            .collect();
        let margins = regs.margin(goal).to_vec();
        self.give_back(work);
        (values, margins)
    }
}

/// `base` with the contacts of `pairs` removed (they are written per candidate), contacts made
/// known when `pairs` is given.
fn base_for(base: &WorldState, pairs: Option<&[(Slot, Slot)]>, slots: usize) -> WorldState {
    let Some(pairs) = pairs else {
        return base.clone();
    };
    let mut b = base.clone();
    let mut c = ContactSet::new(slots);
    for x in 0..slots as Slot {
        for y in x..slots as Slot {
            let cleared = pairs
                .iter()
                .any(|&(p, q)| (p, q) == (x, y) || (q, p) == (x, y));
            if !cleared && base.in_contact(x, y) == Some(true) {
                c.insert(x, y);
            }
        }
    }
    b.contacts = Some(c);
    b
}

fn apply(batch: &mut StateBatch, ov: &Overrides) {
    let n = ov.n;
    if let Some((a, slots)) = &ov.pos {
        let k = slots.len();
        for i in 0..n {
            for (j, &s) in slots.iter().enumerate() {
                let o = (i * k + j) * 3;
                let p = Vector3::new(a.get(o), a.get(o + 1), a.get(o + 2));
                if p.iter().any(|x| x.is_nan()) {
                    batch.clear_position(i, s);
                } else {
                    batch.set_position(i, s, p);
                }
            }
        }
    }
    if let Some((a, slots, quat)) = &ov.rot {
        let k = slots.len();
        for i in 0..n {
            for (j, &s) in slots.iter().enumerate() {
                let r = if *quat {
                    let o = (i * k + j) * 4;
                    Pose {
                        pos: [0.0; 3],
                        quat_wxyz: Some([a.get(o), a.get(o + 1), a.get(o + 2), a.get(o + 3)]),
                        rot: None,
                    }
                    .rotation()
                } else {
                    let o = (i * k + j) * 9;
                    let m = Matrix3::from_fn(|r, c| a.get(o + r * 3 + c));
                    (!m.iter().any(|x| x.is_nan())).then_some(m)
                };
                batch.set_rotation(i, s, r);
            }
        }
    }
    if let Some((a, joints)) = &ov.joints {
        let k = joints.len();
        for i in 0..n {
            for (j, &js) in joints.iter().enumerate() {
                let q = a.get(i * k + j);
                batch.set_joint(i, js, (!q.is_nan()).then_some(q));
            }
        }
    }
    if let Some((a, pairs)) = &ov.contacts {
        let k = pairs.len();
        for (j, &(x, y)) in pairs.iter().enumerate() {
            batch.set_contact_lanes(x, y, |i| {
                let c = a.get(i * k + j);
                c != 0.0 && !c.is_nan()
            });
        }
    }
}

/// Channel-major events (`values[c * lanes + i]`) as lane-major rows (`[i * C + c]`).
fn lanes_major(ev: &EventBatch) -> Vec<f64> {
    let (n, c) = (ev.lanes, ev.channels);
    let mut out = vec![0.0; n * c];
    for ch in 0..c {
        let col = ev.channel(ch);
        for (i, &x) in col.iter().enumerate() {
            out[i * c + ch] = x;
        }
    }
    out
}

fn check_shape(what: &str, got: &[usize], want: &[Option<usize>], doc: &str) -> PyResult<()> {
    let ok =
        got.len() == want.len() && got.iter().zip(want).all(|(g, w)| w.is_none_or(|w| w == *g));
    if ok {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{what} must have shape {doc}, got {got:?}"
        )))
    }
}

#[pymethods]
impl Verifier {
    /// The event schema: one channel name per entry of an event vector, in order.
    #[getter]
    fn schema(&self) -> Vec<String> {
        self.v
            .schema()
            .channels
            .iter()
            .map(|c| c.name.clone())
            .collect()
    }
    /// Each channel's group: ``"b"`` (binary), ``"r"`` (distances, margins, progress),
    /// ``"q"`` (joint and contact progress), ``"s"`` (success), ``"u"`` (uncertainty).
    #[getter]
    fn groups(&self) -> Vec<&'static str> {
        self.v
            .schema()
            .channels
            .iter()
            .map(|c| c.group.name())
            .collect()
    }
    /// The index of channel ``name`` in the schema (``ValueError`` if there is none).
    fn index(&self, name: &str) -> PyResult<usize> {
        self.v.schema().index(name).ok_or_else(|| {
            PyValueError::new_err(format!("`{name}` is not a channel of the schema"))
        })
    }
    /// Entity names in slot order: the ``E`` axis of ``State.positions`` and the default
    /// ``entities`` of ``score_batch``.
    #[getter]
    fn entities(&self) -> Vec<String> {
        self.names.entities.clone()
    }
    /// Joint names in slot order: the ``J`` axis of ``State.joints`` and the default
    /// ``joint_names`` of ``score_batch``.
    #[getter]
    fn joints(&self) -> Vec<String> {
        self.names.joints.clone()
    }
    /// ``"libero"`` or ``"strict"``.
    #[getter]
    fn profile(&self) -> &'static str {
        self.v.profile().name()
    }
    /// The end-effector's entity name (the scene's ``agent``), if any.
    #[getter]
    fn eef(&self) -> Option<String> {
        self.v
            .eef()
            .map(|s| self.names.entities[s as usize].clone())
    }
    /// The weights of S = S_task + λ_s S_semantic + λ_p S_physical − λ_u U, and d_max.
    #[getter]
    fn weights(&self) -> HashMap<&'static str, f64> {
        let w = self.v.weights();
        HashMap::from([
            ("lambda_s", w.lambda_s),
            ("lambda_p", w.lambda_p),
            ("lambda_u", w.lambda_u),
            ("d_max", w.d_max),
        ])
    }
    /// The lowered program and the event schema as ``evwm compile --emit program`` prints them.
    fn program(&self) -> String {
        format!(
            "{}\n{}",
            self.v.program().program().render(self.v.graph()),
            self.v.schema().render()
        )
    }

    /// Convert one ``evwm.frame/1`` record (a dict as a log holds it, or its JSON text) into a
    /// state of this verifier's layout. ``type`` and ``t`` may be left out.
    fn state(&self, frame: &Bound<'_, PyAny>) -> PyResult<State> {
        let f = read_frame(frame)?;
        Ok(State {
            st: self.v.state(&f),
            names: self.names.clone(),
            id: NEXT_STATE.fetch_add(1, Ordering::Relaxed),
        })
    }

    /// The labeler g_task(s0, st): one float per schema channel (``(C,)`` float64). b and s
    /// channels are 1, 0 or 0.5 (unknown); r and q channels are NaN where unknown.
    fn labels<'py>(
        &self,
        py: Python<'py>,
        s0: &Bound<'py, State>,
        st: &Bound<'py, State>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (a, b) = (self.own(s0, "s0")?, self.own(st, "st")?);
        let ev = py.detach(|| self.v.labels(&a.st, &b.st));
        Ok(PyArray1::from_vec(py, ev))
    }

    /// The score terms of one event vector (``C`` floats: a labeler's or a predictor's):
    /// ``{"task", "semantic", "physical", "uncertainty", "total"}``.
    fn score<'py>(
        &self,
        py: Python<'py>,
        events: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let ev = vector(events, "events")?;
        let c = self.v.schema().len();
        if ev.len() != c {
            return Err(PyValueError::new_err(format!(
                "events must have shape ({c},) (one value per schema channel), got ({},)",
                ev.len()
            )));
        }
        let s = py.detach(|| self.v.score(&ev));
        let d = PyDict::new(py);
        d.set_item("task", s.task)?;
        d.set_item("semantic", s.semantic)?;
        d.set_item("physical", s.physical)?;
        d.set_item("uncertainty", s.uncertainty)?;
        d.set_item("total", s.total)?;
        Ok(d)
    }

    /// Score predicted event vectors: ``events`` is ``(N, C)`` float32/float64, C-contiguous,
    /// in schema order. Returns ``{"total", "task", "semantic", "physical", "uncertainty"}``,
    /// each an ``(N,)`` float64 array.
    fn score_events<'py>(
        &self,
        py: Python<'py>,
        events: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let a = floats(events, "events", false)?;
        let c = self.v.schema().len();
        let shape = a.shape();
        check_shape("events", &shape, &[None, Some(c)], &format!("(N, {c})"))?;
        let n = shape[0];
        let s = a.slice();
        let scores = py.detach(|| {
            let mut ev = EventBatch {
                lanes: n,
                channels: c,
                values: vec![0.0; n * c],
            };
            for i in 0..n {
                for ch in 0..c {
                    ev.values[ch * n + i] = s.get(i * c + ch);
                }
            }
            let mut out = Vec::with_capacity(n);
            self.v.score_events(&ev, &mut out);
            out
        });
        self.scores_dict(py, &scores, None)
    }

    /// Label and score N candidate states against ``s0`` in one call.
    ///
    /// Each candidate starts as ``base`` (default: ``s0``) with these arrays written over it
    /// (float32 or float64, C-contiguous; ``K = len(entities)``, default every entity in
    /// ``Verifier.entities`` order):
    ///
    /// - ``positions``: ``(N, K, 3)`` world positions; a NaN makes that position unknown.
    /// - ``orientations``: ``(N, K, 3, 3)`` row-major matrices (frame to world) or
    ///   ``(N, K, 4)`` quaternions (w, x, y, z); NaN makes it unknown.
    /// - ``joints``: ``(N, J)``, ``J = len(joint_names)`` (default ``Verifier.joints``); NaN
    ///   makes it unknown.
    /// - ``contacts``: ``(N, P)`` bool or float, one column per pair of ``contact_pairs``
    ///   (required with it): nonzero means in contact, 0 (or NaN) not; the other pairs keep
    ///   ``base``'s contacts.
    ///
    /// Returns ``{"total", "task", "semantic", "physical", "uncertainty"}``, each an ``(N,)``
    /// float64 array, and with ``events=True`` also ``"events"``, ``(N, C)``. The GIL is
    /// released while the batch is labelled and scored.
    #[pyo3(signature = (s0, positions = None, orientations = None, joints = None, contacts = None, *, base = None, entities = None, joint_names = None, contact_pairs = None, events = false))]
    #[allow(clippy::too_many_arguments)]
    fn score_batch<'py>(
        &self,
        py: Python<'py>,
        s0: &Bound<'py, State>,
        positions: Option<&Bound<'py, PyAny>>,
        orientations: Option<&Bound<'py, PyAny>>,
        joints: Option<&Bound<'py, PyAny>>,
        contacts: Option<&Bound<'py, PyAny>>,
        base: Option<&Bound<'py, State>>,
        entities: Option<Vec<String>>,
        joint_names: Option<Vec<String>>,
        contact_pairs: Option<Vec<(String, String)>>,
        events: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let s0 = self.own(s0, "s0")?;
        let base = match base {
            Some(b) => self.own(b, "base")?,
            None => s0,
        };
        let parsed = self.parse(
            [positions, orientations, joints, contacts],
            entities,
            joint_names,
            contact_pairs,
        )?;
        let ov = parsed.overrides();
        let (scores, ev) = py.detach(|| self.run_batch(&s0.st, base, &ov, events));
        self.scores_dict(py, &scores, ev)
    }

    /// The goal alone on N candidates (the compiled program, without the labeler's other
    /// channels): ``{"value": (N,) 1.0 / 0.0 / 0.5 (unknown), "margin": (N,) NaN where
    /// unknown}``. Takes the arguments of ``score_batch`` (without ``events``).
    #[pyo3(signature = (s0, positions = None, orientations = None, joints = None, contacts = None, *, base = None, entities = None, joint_names = None, contact_pairs = None))]
    #[allow(clippy::too_many_arguments)]
    fn goal_batch<'py>(
        &self,
        py: Python<'py>,
        s0: &Bound<'py, State>,
        positions: Option<&Bound<'py, PyAny>>,
        orientations: Option<&Bound<'py, PyAny>>,
        joints: Option<&Bound<'py, PyAny>>,
        contacts: Option<&Bound<'py, PyAny>>,
        base: Option<&Bound<'py, State>>,
        entities: Option<Vec<String>>,
        joint_names: Option<Vec<String>>,
        contact_pairs: Option<Vec<(String, String)>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let s0 = self.own(s0, "s0")?;
        let base = match base {
            Some(b) => self.own(b, "base")?,
            None => s0,
        };
        let parsed = self.parse(
            [positions, orientations, joints, contacts],
            entities,
            joint_names,
            contact_pairs,
        )?;
        let ov = parsed.overrides();
        let (values, margins) = py.detach(|| self.run_goal(&s0.st, base, &ov));
        let d = PyDict::new(py);
        d.set_item("value", PyArray1::from_vec(py, values))?;
        d.set_item("margin", PyArray1::from_vec(py, margins))?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "<Verifier {} (profile {}, {} channels, {} entities)>",
            self.v.graph().problem,
            self.v.profile().name(),
            self.v.schema().len(),
            self.names.entities.len()
        )
    }
}

/// `score_batch`'s arrays, checked, with the slots they write.
struct Parsed<'py> {
    n: usize,
    pos: Option<Floats<'py>>,
    rot: Option<Floats<'py>>,
    jnt: Option<Floats<'py>>,
    con: Option<Floats<'py>>,
    slots: Vec<Slot>,
    jslots: Vec<JointSlot>,
    pairs: Option<Vec<(Slot, Slot)>>,
    quat: bool,
}

impl Parsed<'_> {
    fn overrides(&self) -> Overrides<'_> {
        Overrides {
            n: self.n,
            pos: self.pos.as_ref().map(|a| (a.slice(), self.slots.clone())),
            rot: self
                .rot
                .as_ref()
                .map(|a| (a.slice(), self.slots.clone(), self.quat)),
            joints: self.jnt.as_ref().map(|a| (a.slice(), self.jslots.clone())),
            contacts: match (&self.con, &self.pairs) {
                (Some(a), Some(p)) => Some((a.slice(), p.clone())),
                _ => None,
            },
        }
    }
}

impl Verifier {
    /// Check `score_batch`'s arrays against each other and the layout.
    fn parse<'py>(
        &self,
        arrays: [Option<&Bound<'py, PyAny>>; 4],
        entities: Option<Vec<String>>,
        joint_names: Option<Vec<String>>,
        contact_pairs: Option<Vec<(String, String)>>,
    ) -> PyResult<Parsed<'py>> {
        let [positions, orientations, joints, contacts] = arrays;
        let slots: Vec<Slot> = match &entities {
            Some(names) => names
                .iter()
                .map(|n| self.names.slot(n, "entities"))
                .collect::<PyResult<_>>()?,
            None => (0..self.names.entities.len() as Slot).collect(),
        };
        let jslots: Vec<JointSlot> = match &joint_names {
            Some(names) => names
                .iter()
                .map(|n| self.names.joint(n, "joint_names"))
                .collect::<PyResult<_>>()?,
            None => (0..self.names.joints.len() as JointSlot).collect(),
        };
        let k = slots.len();
        let j = jslots.len();
        let pos = positions
            .map(|a| floats(a, "positions", false))
            .transpose()?;
        let rot = orientations
            .map(|a| floats(a, "orientations", false))
            .transpose()?;
        let jnt = joints.map(|a| floats(a, "joints", false)).transpose()?;
        let con = contacts.map(|a| floats(a, "contacts", true)).transpose()?;
        let pairs: Option<Vec<(Slot, Slot)>> = match (&con, &contact_pairs) {
            (Some(_), None) => {
                return Err(PyValueError::new_err(
                    "contacts needs contact_pairs: the (entity, entity) pair of each column",
                ))
            }
            (None, Some(_)) => {
                return Err(PyValueError::new_err(
                    "contact_pairs was given without contacts",
                ))
            }
            (Some(_), Some(p)) => Some(
                p.iter()
                    .map(|(a, b)| {
                        let (a, b) = (
                            self.names.slot(a, "contact_pairs")?,
                            self.names.slot(b, "contact_pairs")?,
                        );
                        Ok((a.min(b), a.max(b)))
                    })
                    .collect::<PyResult<_>>()?,
            ),
            (None, None) => None,
        };
        // N from the first array given; every array must agree.
        let mut n: Option<(usize, &str)> = None;
        let mut take_n = |what: &'static str, a: &Option<Floats>| -> PyResult<()> {
            if let Some(a) = a {
                let sh = a.shape();
                let m = sh.first().copied().unwrap_or(0);
                match n {
                    Some((n0, w0)) if n0 != m => {
                        return Err(PyValueError::new_err(format!(
                            "{what} has {m} candidates (shape {sh:?}) but {w0} has {n0}"
                        )))
                    }
                    None => n = Some((m, what)),
                    _ => {}
                }
            }
            Ok(())
        };
        if let Some(a) = &pos {
            check_shape(
                "positions",
                &a.shape(),
                &[None, Some(k), Some(3)],
                &format!("(N, {k}, 3)"),
            )?;
        }
        let mut quat = false;
        if let Some(a) = &rot {
            let sh = a.shape();
            if sh.len() == 3 {
                check_shape(
                    "orientations",
                    &sh,
                    &[None, Some(k), Some(4)],
                    &format!("(N, {k}, 3, 3) or (N, {k}, 4)"),
                )?;
                quat = true;
            } else {
                check_shape(
                    "orientations",
                    &sh,
                    &[None, Some(k), Some(3), Some(3)],
                    &format!("(N, {k}, 3, 3) or (N, {k}, 4)"),
                )?;
            }
        }
        if let Some(a) = &jnt {
            check_shape("joints", &a.shape(), &[None, Some(j)], &format!("(N, {j})"))?;
        }
        if let (Some(a), Some(p)) = (&con, &pairs) {
            let pn = p.len();
            check_shape(
                "contacts",
                &a.shape(),
                &[None, Some(pn)],
                &format!("(N, {pn})"),
            )?;
        }
        take_n("positions", &pos)?;
        take_n("orientations", &rot)?;
        take_n("joints", &jnt)?;
        take_n("contacts", &con)?;
        let Some((n, _)) = n else {
            return Err(PyValueError::new_err(
                "score_batch needs at least one of positions, orientations, joints or contacts",
            ));
        };
        Ok(Parsed {
            n,
            pos,
            rot,
            jnt,
            con,
            slots,
            jslots,
            pairs,
            quat,
        })
    }
}
