//! The compiled verifier a planner calls: event schema, labeler and score terms.
//!
//! A [`Verifier`] is built from a spec (and optionally the scene it runs in). It holds the
//! spec's lowered program bound to the world layout, the **event schema** (named channels in
//! the paper's groups b, r, q, s, u; see [`Group`]), the labeler thresholds and the score
//! weights of the spec's `(:verifier ...)` section. Then:
//!
//! - [`Verifier::labels`]`(s0, st)` is the labeler g_task(s₀, s_t): a deterministic map from two
//!   states to one event vector (one `f64` per channel);
//! - [`Verifier::score`]`(events)` gives the score terms and S from an event vector alone, so
//!   the same terms score labelled (ground-truth) and predicted events;
//! - [`Verifier::score_batch`]`(s0, batch)` labels and scores every lane of a
//!   [`StateBatch`] of candidate states.
//!
//! Channel values: b and s are 1 (true), 0 (false) or ½ (unknown: an input was missing);
//! a predictor may write probabilities. r are metres (or margins: metres, radians, ±1 for
//! symbolic atoms), NaN when unknown. q are progress fractions in [0, 1], NaN when unknown.
//! u is in [0, 1]. What each channel and term means is in `docs/VERIFIER.md`.

use crate::program::{BoundProgram, Registers};
use evwm_compiler::graph::{AtomId, EntityKind, Graph};
use evwm_compiler::lower::{self, Reg};
use evwm_compiler::Diagnostic;
use evwm_stdlib::batch::StateBatch;
use evwm_stdlib::kernels::events::Thresholds;
use evwm_stdlib::kernels::shape;
use evwm_stdlib::kernels::{Primitive, Profile, Truth};
use evwm_stdlib::registry::Channels;
use evwm_stdlib::state::{Frame, Scene};
use evwm_stdlib::table::{Cmp, JointTest};
use evwm_stdlib::world::{JointSlot, Layout, Role, Slot, WorldState};
use std::fmt;

/// The paper's event groups e = {b, r, q, s, u}.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Group {
    /// Binary events.
    B,
    /// Continuous distances, margins and progress.
    R,
    /// Joint and contact progress.
    Q,
    /// Success (the goal, aligned with the benchmark's check).
    S,
    /// Uncertainty.
    U,
}

impl Group {
    pub fn name(self) -> &'static str {
        match self {
            Group::B => "b",
            Group::R => "r",
            Group::Q => "q",
            Group::S => "s",
            Group::U => "u",
        }
    }
}

/// A joint event's definition: the entity's joints, the goal direction σ and the kernel test.
#[derive(Clone, Debug, PartialEq)]
pub struct JointEvent {
    pub joints: Vec<JointSlot>,
    /// +1 when the goal test is `q > c` or `q ≥ c`, −1 when it is `q < c`.
    pub sigma: f64,
    pub test: JointTest,
    /// `close`/`turnoff`: every joint; `open`/`turnon`: any joint.
    pub all: bool,
}

/// Where a channel's value comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum ChannelSource {
    /// A program register's verdict (b, s).
    Verdict(Reg),
    /// A program register's margin (r).
    Margin(Reg),
    /// ‖p_o(t) − p_o(0)‖ > τ_move.
    Moved(Slot),
    /// ‖p_o(t) − p_eef(t)‖ < τ_eef.
    NearEef(Slot),
    /// z_o(t) − z_o(0) > τ_lift.
    Lifted(Slot),
    /// ‖p_a(t) − p_target(t)‖ < τ_place.
    Placed(Slot, Slot),
    /// σ_j·(q_j(t) − q_j(0)) > τ_j, any or all joints.
    Joint(JointEvent),
    /// The goal's logic over each goal atom's proxy event (channel indices by register).
    Composite,
    /// ‖p_a(t) − p_target(t)‖.
    Dist(Slot, Slot),
    /// ρ = (d₀ − d_t) / (d₀ + ε) of the distance to the target, clamped to [−1, 1] (it is at
    /// most 1; an object that starts at its target would otherwise make it unbounded below).
    Progress(Slot, Slot),
    /// The Chamfer distance between the parts of an object and of its target shape
    /// (`evwm_stdlib::kernels::shape`).
    Chamfer(Slot, Slot),
    /// ρ = (c₀ − c_t) / (c₀ + ε) of the Chamfer distance, clamped to [−1, 1].
    ChamferProgress(Slot, Slot),
    /// ‖p_o(t) − p_o(0)‖.
    MoveDist(Slot),
    /// ‖p_o(t) − p_eef(t)‖.
    EefDist(Slot),
    /// Fraction of the top-level goal conjuncts that hold (unknown counts ½).
    SubgoalFraction,
    /// Progress of a joint from its initial value to the class threshold, in [0, 1].
    JointProgress(JointEvent),
    /// The contact a goal atom requires, as 1 / 0 / ½.
    Contact(Slot, Slot),
    /// Fraction of b and s channels the labeler could not decide.
    Uncertainty,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Channel {
    pub name: String,
    pub group: Group,
    pub source: ChannelSource,
}

/// The named channels of a compiled task, in order: an event vector has one value per channel.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EventSchema {
    pub channels: Vec<Channel>,
}

impl EventSchema {
    pub fn len(&self) -> usize {
        self.channels.len()
    }
    pub fn is_empty(&self) -> bool {
        self.channels.is_empty()
    }
    pub fn index(&self, name: &str) -> Option<usize> {
        self.channels.iter().position(|c| c.name == name)
    }
    /// One line per channel: index, group, name.
    pub fn render(&self) -> String {
        let mut s = String::new();
        for (i, c) in self.channels.iter().enumerate() {
            s.push_str(&format!("{i:>3} {} {}\n", c.group.name(), c.name));
        }
        s
    }
}

/// Weights of S and the distance scale of S_task.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Weights {
    pub lambda_s: f64,
    pub lambda_p: f64,
    pub lambda_u: f64,
    pub d_max: f64,
}

impl Weights {
    pub fn from_options(cfg: &evwm_compiler::graph::VerifierConfig) -> Self {
        let get = |k: &str| evwm_compiler::graph::verifier_option(cfg, k);
        Weights {
            lambda_s: get("lambda_s"),
            lambda_p: get("lambda_p"),
            lambda_u: get("lambda_u"),
            d_max: get("d_max"),
        }
    }
}

/// The score terms of one event vector.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Score {
    pub task: f64,
    pub semantic: f64,
    pub physical: f64,
    pub uncertainty: f64,
    /// S = S_task + λ_s S_semantic + λ_p S_physical − λ_u U.
    pub total: f64,
}

/// Which channels each score term reads (indices into the schema).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ScoreTerms {
    /// A navigation task (domain `navigation`): S_task's p is the progress ρ, not the subgoals.
    pub navigation: bool,
    /// A deformable task (domain `deformable`): S_task's p is the Chamfer progress ρ and d the
    /// Chamfer distance.
    pub deformable: bool,
    pub success: usize,
    pub subgoals: Vec<usize>,
    /// Target distances read by the exp(−d/d_max) term of S_task.
    pub distances: Vec<usize>,
    /// Progress channels ρ (navigation and deformable: S_task's p).
    pub rho: Vec<usize>,
    /// `(atom verdict, proxy event)` pairs that must agree (S_semantic).
    pub agreements: Vec<(usize, usize)>,
    /// `moved(o)` of objects the goal does not mention: should stay 0 (S_semantic).
    pub distractors: Vec<usize>,
    /// `(margin channel, scale)`: 0.5 + 0.5·tanh(m / scale) (S_physical).
    pub margins: Vec<(usize, f64)>,
    /// q channels in [0, 1] (S_physical).
    pub progress: Vec<usize>,
    pub uncertainty: usize,
}

/// Why a verifier could not be built from a spec.
#[derive(Clone, Debug)]
pub struct SpecError {
    pub diagnostics: Vec<Diagnostic>,
}

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let errs: Vec<&Diagnostic> = self.diagnostics.iter().filter(|d| d.is_error()).collect();
        write!(f, "the spec does not compile ({} errors)", errs.len())?;
        if let Some(d) = errs.first() {
            write!(f, ": {} {}", d.code, d.message)?;
        }
        Ok(())
    }
}

impl std::error::Error for SpecError {}

/// Event vectors of a batch, channel-major: `values[channel * lanes + lane]`.
#[derive(Clone, Debug, Default)]
pub struct EventBatch {
    pub lanes: usize,
    pub channels: usize,
    pub values: Vec<f64>,
}

impl EventBatch {
    /// One channel's values over the lanes (empty when the batch has no such channel).
    pub fn channel(&self, c: usize) -> &[f64] {
        self.values
            .get(c * self.lanes..(c + 1) * self.lanes)
            .unwrap_or(&[])
    }
    /// One value; NaN outside the batch.
    pub fn get(&self, c: usize, lane: usize) -> f64 {
        if lane >= self.lanes {
            return f64::NAN;
        }
        self.values
            .get(c * self.lanes + lane)
            .copied()
            .unwrap_or(f64::NAN)
    }
    /// The event vector of one lane.
    pub fn lane(&self, lane: usize) -> Vec<f64> {
        (0..self.channels).map(|c| self.get(c, lane)).collect()
    }
}

/// ε of the progress ρ.
const RHO_EPS: f64 = 1e-6;

fn truth_value(t: Truth) -> f64 {
    match t {
        Truth::True => 1.0,
        Truth::False => 0.0,
        Truth::Unknown => 0.5,
    }
}

fn bool_value(b: Option<bool>) -> f64 {
    truth_value(Truth::from(b))
}

/// The compiled verifier of one spec in one scene.
#[derive(Clone, Debug)]
pub struct Verifier {
    graph: Graph,
    profile: Profile,
    program: BoundProgram,
    thresholds: Thresholds,
    weights: Weights,
    schema: EventSchema,
    terms: ScoreTerms,
    eef: Option<Slot>,
    /// For the composite channel: the proxy channel of each atom register.
    proxies: Vec<Option<usize>>,
    goal_reg: Reg,
}

impl Verifier {
    /// Compile `text` with the stdlib domains, without a scene (site sizes and joints from the
    /// spec and stdlib defaults; no end-effector).
    pub fn from_spec(text: &str, profile: Profile) -> Result<Verifier, SpecError> {
        Verifier::from_spec_in(text, None, profile)
    }

    /// Compile `text` with the stdlib domains for `scene` (which may name an `agent`, the
    /// end-effector).
    pub fn from_spec_in(
        text: &str,
        scene: Option<&Scene>,
        profile: Profile,
    ) -> Result<Verifier, SpecError> {
        let (domains, _) = evwm_stdlib::domain_set();
        let out = evwm_compiler::compile(text, &domains);
        match out.graph {
            Some(g) => Ok(Verifier::new(g, scene, profile)),
            None => Err(SpecError {
                diagnostics: out.diagnostics,
            }),
        }
    }

    /// The verifier of a compiled graph in `scene` (if any).
    pub fn new(graph: Graph, scene: Option<&Scene>, profile: Profile) -> Verifier {
        let layout = Layout::new(Some(&graph), scene);
        let mut roots = vec![("goal".to_string(), graph.goal)];
        let conjuncts = lower::goal_conjuncts(&graph);
        for (k, c) in conjuncts.iter().enumerate() {
            roots.push((format!("subgoal[{k}]"), *c));
        }
        let program = lower::lower(&graph, &roots);
        let goal_reg = program.outputs[0].reg;
        let program = BoundProgram::new(&graph, program, layout);
        let thresholds = Thresholds::from_options(&graph.verifier);
        let weights = Weights::from_options(&graph.verifier);
        let mut v = Verifier {
            graph,
            profile,
            program,
            thresholds,
            weights,
            schema: EventSchema::default(),
            terms: ScoreTerms::default(),
            eef: None,
            proxies: Vec::new(),
            goal_reg,
        };
        v.build_schema(&conjuncts);
        v
    }

    fn build_schema(&mut self, conjuncts: &[evwm_compiler::graph::NodeId]) {
        let g = &self.graph;
        let layout = self.program.layout();
        let prog = self.program.program();
        let th = self.thresholds;
        let name = |s: Slot| layout.entity(s).name.clone();
        let mut ch: Vec<Channel> = Vec::new();
        let mut terms = ScoreTerms::default();
        let push = |ch: &mut Vec<Channel>, name: String, group: Group, source: ChannelSource| {
            ch.push(Channel {
                name,
                group,
                source,
            });
            ch.len() - 1
        };
        let geometric = layout.domain == evwm_stdlib::world::DomainKind::Geometric;
        let navigation = g.domain == "navigation";
        terms.navigation = navigation;
        let deformable = g.domain == "deformable";
        terms.deformable = deformable;

        // The end-effector: a scene `agent`, else an entity of category `gripper`.
        self.eef = layout
            .entities()
            .iter()
            .position(|e| e.role == Role::Agent)
            .or_else(|| {
                layout
                    .entities()
                    .iter()
                    .position(|e| e.category.as_deref() == Some("gripper"))
            })
            .map(|i| i as Slot);
        let eef = self.eef;

        let atom_reg = |a: AtomId| {
            prog.atoms
                .iter()
                .find(|(_, x)| *x == a)
                .map(|(r, _)| *r)
                .expect("goal atom lowered")
        };
        let goal_atoms = g.atoms_under(g.goal);
        let mut mentioned = vec![false; layout.len()];
        let mut proxies = vec![None; prog.len()];
        let mut all_proxied = geometric && !goal_atoms.is_empty();

        // b: each goal atom, and its proxy event.
        for &a in &goal_atoms {
            let atom = &g.atoms[a];
            let reg = atom_reg(a);
            let text = g.atom_text(a);
            let vi = push(&mut ch, text.clone(), Group::B, ChannelSource::Verdict(reg));
            let slots: Vec<Slot> = atom.args.iter().map(|&e| layout.graph_slot(e)).collect();
            for &s in &slots {
                mentioned[s as usize] = true;
            }
            if !geometric {
                continue;
            }
            let prim = Primitive::resolve(layout, &atom.predicate);
            let proxy = match (prim.map(|p| (p, p.def().channels)), slots.as_slice()) {
                (Some((_, Channels::Placement)), &[x, t]) => Some(push(
                    &mut ch,
                    format!("placed({}, {})", name(x), name(t)),
                    Group::B,
                    ChannelSource::Placed(x, t),
                )),
                (Some((p, Channels::Articulation(_))), &[x]) => {
                    joint_event(layout, p, x).map(|je| {
                        push(
                            &mut ch,
                            format!("joint{text}"),
                            Group::B,
                            ChannelSource::Joint(je),
                        )
                    })
                }
                (Some((_, Channels::Lift)), &[x]) => Some(push(
                    &mut ch,
                    format!("lifted({})", name(x)),
                    Group::B,
                    ChannelSource::Lifted(x),
                )),
                // Event, contact, goal-radius and shape atoms are their own proxies.
                (Some((_, Channels::Itself | Channels::Reach | Channels::Shape)), _) => Some(vi),
                _ => None,
            };
            match proxy {
                Some(p) => {
                    proxies[reg as usize] = Some(p);
                    if p != vi {
                        terms.agreements.push((vi, p));
                    }
                }
                None => all_proxied = false,
            }
        }

        // b: object events.
        let objects: Vec<Slot> = (0..g.entities.len())
            .filter(|&i| {
                let e = &g.entities.values()[i];
                e.kind == EntityKind::Object
                    && layout.entity(i as Slot).role == Role::Body
                    && Some(i as Slot) != eef
                    && !e.has_type("landmark")
                    // A deformable object is its parts (its Chamfer channels below); a target
                    // shape is a marker, not something that should stay put.
                    && !e.has_type("deformable")
                    && !e.has_type("target_shape")
            })
            .map(|i| i as Slot)
            .collect();
        let mut moved = Vec::new();
        if geometric {
            for &o in &objects {
                let m = push(
                    &mut ch,
                    format!("moved({})", name(o)),
                    Group::B,
                    ChannelSource::Moved(o),
                );
                moved.push(m);
                if !mentioned[o as usize] {
                    terms.distractors.push(m);
                }
                if navigation || deformable {
                    continue;
                }
                push(
                    &mut ch,
                    format!("near_eef({})", name(o)),
                    Group::B,
                    ChannelSource::NearEef(o),
                );
                push(
                    &mut ch,
                    format!("lifted({})", name(o)),
                    Group::B,
                    ChannelSource::Lifted(o),
                );
            }
        }
        // b: subgoals and the composite.
        for (k, c) in conjuncts.iter().enumerate() {
            let reg = prog.node_reg(*c).expect("conjunct lowered");
            terms.subgoals.push(push(
                &mut ch,
                format!("subgoal[{k}]"),
                Group::B,
                ChannelSource::Verdict(reg),
            ));
        }
        if all_proxied {
            push(
                &mut ch,
                "composite".into(),
                Group::B,
                ChannelSource::Composite,
            );
        }

        // r: margins, distances, progress.
        terms.success = usize::MAX;
        push(
            &mut ch,
            "margin(goal)".into(),
            Group::R,
            ChannelSource::Margin(self.goal_reg),
        );
        for &a in &goal_atoms {
            let atom = &g.atoms[a];
            let reg = atom_reg(a);
            let mi = push(
                &mut ch,
                format!("margin{}", g.atom_text(a)),
                Group::R,
                ChannelSource::Margin(reg),
            );
            if !geometric {
                continue;
            }
            let slots: Vec<Slot> = atom.args.iter().map(|&e| layout.graph_slot(e)).collect();
            let channels = Primitive::resolve(layout, &atom.predicate).map(|p| p.def().channels);
            match (channels, slots.as_slice()) {
                (Some(c @ (Channels::Placement | Channels::Reach)), &[x, t]) => {
                    let scale = if c == Channels::Reach {
                        layout.tau_g
                    } else {
                        th.tau_place
                    };
                    terms.margins.push((mi, scale));
                    let d = push(
                        &mut ch,
                        format!("dist({}, {})", name(x), name(t)),
                        Group::R,
                        ChannelSource::Dist(x, t),
                    );
                    terms.distances.push(d);
                    let r = push(
                        &mut ch,
                        format!("progress({}, {})", name(x), name(t)),
                        Group::R,
                        ChannelSource::Progress(x, t),
                    );
                    terms.rho.push(r);
                }
                (Some(Channels::Shape), &[x, t]) => {
                    terms.margins.push((mi, layout.tau_chamfer));
                    let d = push(
                        &mut ch,
                        format!("chamfer({}, {})", name(x), name(t)),
                        Group::R,
                        ChannelSource::Chamfer(x, t),
                    );
                    terms.distances.push(d);
                    let r = push(
                        &mut ch,
                        format!("chamfer_progress({}, {})", name(x), name(t)),
                        Group::R,
                        ChannelSource::ChamferProgress(x, t),
                    );
                    terms.rho.push(r);
                }
                (Some(Channels::Lift), _) => terms.margins.push((mi, th.tau_lift)),
                (Some(Channels::Articulation(_)), _) => terms.margins.push((mi, th.tau_j)),
                _ => {}
            }
        }
        if geometric {
            for &o in &objects {
                push(
                    &mut ch,
                    format!("move_dist({})", name(o)),
                    Group::R,
                    ChannelSource::MoveDist(o),
                );
                if navigation || deformable {
                    continue;
                }
                push(
                    &mut ch,
                    format!("eef_dist({})", name(o)),
                    Group::R,
                    ChannelSource::EefDist(o),
                );
            }
        }
        push(
            &mut ch,
            "subgoal_fraction".into(),
            Group::R,
            ChannelSource::SubgoalFraction,
        );

        // q: joint progress and required contacts of goal atoms.
        if geometric {
            for &a in &goal_atoms {
                let atom = &g.atoms[a];
                let slots: Vec<Slot> = atom.args.iter().map(|&e| layout.graph_slot(e)).collect();
                let prim = Primitive::resolve(layout, &atom.predicate);
                match (prim.map(|p| (p, p.def().channels)), slots.as_slice()) {
                    (Some((p, Channels::Articulation(_))), &[x]) => {
                        if let Some(je) = joint_event(layout, p, x) {
                            terms.progress.push(push(
                                &mut ch,
                                format!("joint_progress{}", g.atom_text(a)),
                                Group::Q,
                                ChannelSource::JointProgress(je),
                            ));
                        }
                    }
                    (Some((p, Channels::Placement)), &[x, t]) => {
                        if let Some(c) = required_contact(layout, self.profile, p, x, t) {
                            terms.progress.push(push(
                                &mut ch,
                                format!("contact({}, {})", name(x), name(c)),
                                Group::Q,
                                ChannelSource::Contact(x, c),
                            ));
                        }
                    }
                    _ => {}
                }
            }
        }

        // s and u.
        terms.success = push(
            &mut ch,
            "success".into(),
            Group::S,
            ChannelSource::Verdict(self.goal_reg),
        );
        terms.uncertainty = push(
            &mut ch,
            "uncertainty".into(),
            Group::U,
            ChannelSource::Uncertainty,
        );

        self.schema = EventSchema { channels: ch };
        self.terms = terms;
        self.proxies = proxies;
    }

    pub fn graph(&self) -> &Graph {
        &self.graph
    }
    pub fn profile(&self) -> Profile {
        self.profile
    }
    pub fn layout(&self) -> &Layout {
        self.program.layout()
    }
    pub fn program(&self) -> &BoundProgram {
        &self.program
    }
    pub fn schema(&self) -> &EventSchema {
        &self.schema
    }
    pub fn terms(&self) -> &ScoreTerms {
        &self.terms
    }
    pub fn thresholds(&self) -> &Thresholds {
        &self.thresholds
    }
    pub fn weights(&self) -> &Weights {
        &self.weights
    }
    /// The end-effector's slot, when the scene has an agent (or the spec a `gripper`).
    pub fn eef(&self) -> Option<Slot> {
        self.eef
    }
    /// A state of this verifier's layout where nothing is known.
    pub fn new_state(&self) -> WorldState {
        WorldState::new(self.layout())
    }
    /// `n` candidate states where nothing is known.
    pub fn new_batch(&self, n: usize) -> StateBatch {
        StateBatch::new(self.layout(), n)
    }
    /// Convert a logged frame into this verifier's layout.
    pub fn state(&self, frame: &Frame) -> WorldState {
        self.layout().state(frame)
    }
    pub fn slot(&self, name: &str) -> Option<Slot> {
        self.layout().slot(name)
    }

    /// The labeler g_task(s₀, s_t): one value per schema channel.
    pub fn labels(&self, s0: &WorldState, st: &WorldState) -> Vec<f64> {
        let batch = StateBatch::from_states(self.layout(), std::slice::from_ref(st));
        self.labels_batch(s0, &batch).lane(0)
    }

    /// The labeler on every lane of `batch`, each lane compared with `s0`.
    pub fn labels_batch(&self, s0: &WorldState, batch: &StateBatch) -> EventBatch {
        let mut regs = Registers::new();
        let mut out = EventBatch::default();
        self.labels_into(s0, batch, &mut regs, &mut out);
        out
    }

    /// [`Verifier::labels_batch`] into caller-owned buffers (no allocation once they are sized).
    pub fn labels_into(
        &self,
        s0: &WorldState,
        batch: &StateBatch,
        regs: &mut Registers,
        out: &mut EventBatch,
    ) {
        let n = batch.len();
        let th = &self.thresholds;
        self.program
            .eval_batch(batch, self.profile, Some((s0, th)), regs);
        let nch = self.schema.len();
        out.lanes = n;
        out.channels = nch;
        out.values.clear();
        out.values.resize(nch * n, 0.0);
        let eef = self.eef;
        for (c, chan) in self.schema.channels.iter().enumerate() {
            if matches!(chan.source, ChannelSource::Composite) {
                // The whole column at once: every channel before it is filled for every lane.
                self.composite_column(c, n, regs, &mut out.values);
                continue;
            }
            for i in 0..n {
                let pos = |s: Slot| batch.position(i, s);
                let v = match &chan.source {
                    ChannelSource::Verdict(r) => truth_value(regs.truth(*r)[i]),
                    ChannelSource::Margin(r) => regs.margin(*r)[i],
                    ChannelSource::Moved(o) => match (s0.position(*o), pos(*o)) {
                        (Some(a), Some(b)) => bool_value(Some((b - a).norm() > th.tau_move)),
                        _ => 0.5,
                    },
                    ChannelSource::NearEef(o) => match (eef.and_then(pos), pos(*o)) {
                        (Some(e), Some(p)) => bool_value(Some((p - e).norm() < th.tau_eef)),
                        _ => 0.5,
                    },
                    ChannelSource::Lifted(o) => match (s0.position(*o), pos(*o)) {
                        (Some(a), Some(b)) => bool_value(Some(b.z - a.z > th.tau_lift)),
                        _ => 0.5,
                    },
                    ChannelSource::Placed(x, t) => match (pos(*x), pos(*t)) {
                        (Some(a), Some(b)) => bool_value(Some((a - b).norm() < th.tau_place)),
                        _ => 0.5,
                    },
                    ChannelSource::Joint(je) => {
                        let mut acc = if je.all { Truth::True } else { Truth::False };
                        for &j in &je.joints {
                            let t = match (s0.joint(j), batch.joint(i, j)) {
                                (Some(q0), Some(q)) => {
                                    Truth::from_bool(je.sigma * (q - q0) > th.tau_j)
                                }
                                _ => Truth::Unknown,
                            };
                            acc = if je.all { acc.and(t) } else { acc.or(t) };
                        }
                        truth_value(acc)
                    }
                    ChannelSource::Composite => unreachable!("filled by composite_column"),
                    ChannelSource::Dist(x, t) => match (pos(*x), pos(*t)) {
                        (Some(a), Some(b)) => (a - b).norm(),
                        _ => f64::NAN,
                    },
                    ChannelSource::Progress(x, t) => {
                        match (s0.position(*x), s0.position(*t), pos(*x), pos(*t)) {
                            (Some(a0), Some(b0), Some(a), Some(b)) => {
                                let d0 = (a0 - b0).norm();
                                ((d0 - (a - b).norm()) / (d0 + RHO_EPS)).clamp(-1.0, 1.0)
                            }
                            _ => f64::NAN,
                        }
                    }
                    ChannelSource::Chamfer(x, t) => shape::distance(self.layout(), pos, *x, *t),
                    ChannelSource::ChamferProgress(x, t) => {
                        let c0 = shape::distance(self.layout(), |s| s0.position(s), *x, *t);
                        let ct = shape::distance(self.layout(), pos, *x, *t);
                        ((c0 - ct) / (c0 + RHO_EPS)).clamp(-1.0, 1.0)
                    }
                    ChannelSource::MoveDist(o) => match (s0.position(*o), pos(*o)) {
                        (Some(a), Some(b)) => (b - a).norm(),
                        _ => f64::NAN,
                    },
                    ChannelSource::EefDist(o) => match (eef.and_then(pos), pos(*o)) {
                        (Some(e), Some(p)) => (p - e).norm(),
                        _ => f64::NAN,
                    },
                    ChannelSource::SubgoalFraction => {
                        let k = self.terms.subgoals.len();
                        if k == 0 {
                            f64::NAN
                        } else {
                            self.terms
                                .subgoals
                                .iter()
                                .map(|&s| out.values[s * n + i])
                                .sum::<f64>()
                                / k as f64
                        }
                    }
                    ChannelSource::JointProgress(je) => joint_progress(je, s0, batch, i),
                    ChannelSource::Contact(a, b) => bool_value(batch.in_contact(i, *a, *b)),
                    ChannelSource::Uncertainty => {
                        let (mut unknown, mut total) = (0usize, 0usize);
                        for (k, ck) in self.schema.channels.iter().enumerate() {
                            if matches!(ck.group, Group::B | Group::S) {
                                total += 1;
                                if out.values[k * n + i] == 0.5 {
                                    unknown += 1;
                                }
                            }
                        }
                        if total == 0 {
                            0.0
                        } else {
                            unknown as f64 / total as f64
                        }
                    }
                };
                out.values[c * n + i] = v;
            }
        }
    }

    /// The composite channel (column `c`): the goal re-evaluated by the program's own forward
    /// loop with each proxied atom read from its proxy event (1 true, 0 false, else unknown) and
    /// every other atom from `regs`.
    fn composite_column(&self, c: usize, n: usize, regs: &Registers, values: &mut [f64]) {
        let from_value = |v: f64| {
            if v == 1.0 {
                Truth::True
            } else if v == 0.0 {
                Truth::False
            } else {
                Truth::Unknown
            }
        };
        let mut cregs = Registers::new();
        let vals: &[f64] = values;
        self.program.run(n, &mut cregs, |r, out_t, out_m| {
            match self.proxies[r] {
                Some(p) => {
                    for (i, t) in out_t.iter_mut().enumerate() {
                        *t = from_value(vals[p * n + i]);
                    }
                }
                None => out_t.copy_from_slice(&regs.truth(r as Reg)[..n]),
            }
            out_m.fill(f64::NAN);
        });
        let goal = cregs.truth(self.goal_reg);
        for i in 0..n {
            values[c * n + i] = truth_value(goal[i]);
        }
    }

    /// The score terms of one event vector (a labeler's or a predictor's). Missing channels
    /// (a vector shorter than the schema) and non-finite values are read as unknown, so the
    /// score is always finite.
    pub fn score(&self, events: &[f64]) -> Score {
        let tm = &self.terms;
        let w = &self.weights;
        let unit = |c: usize| {
            let v = events.get(c).copied().unwrap_or(f64::NAN);
            if v.is_nan() {
                0.5
            } else {
                v.clamp(0.0, 1.0)
            }
        };
        let real = |c: usize| events.get(c).copied().filter(|v| !v.is_nan());
        let mean = |xs: &mut dyn Iterator<Item = f64>| {
            let (mut s, mut k) = (0.0, 0usize);
            for x in xs {
                s += x;
                k += 1;
            }
            (k > 0).then(|| s / k as f64)
        };

        // S_task = 0.45 s + 0.35 p + 0.20 exp(−d/d_max); p is subgoal completion, or for
        // navigation and deformable tasks the progress ρ ∈ [−1, 1] (of the goal distance, of
        // the Chamfer distance).
        let s = unit(tm.success);
        let subgoals = mean(&mut tm.subgoals.iter().map(|&c| unit(c))).unwrap_or(s);
        let p = if tm.navigation || tm.deformable {
            mean(
                &mut tm
                    .rho
                    .iter()
                    .filter_map(|&c| real(c))
                    .map(|r| r.clamp(-1.0, 1.0)),
            )
            .unwrap_or(subgoals)
        } else {
            subgoals
        };
        let d_max = if w.d_max > 0.0 { w.d_max } else { 1.0 };
        let d = mean(
            &mut tm
                .distances
                .iter()
                .filter_map(|&c| real(c))
                .map(|d| d.abs()),
        );
        let task = match d {
            Some(d) => {
                let e = (-d / d_max).exp();
                0.45 * s + 0.35 * p + 0.20 * if e.is_finite() { e } else { 0.0 }
            }
            None => 0.45 * s + 0.55 * p,
        };

        // S_semantic: success agrees with its subgoals, atoms agree with their proxy events,
        // objects the goal does not mention stay where they were.
        let all_sub = tm.subgoals.iter().map(|&c| unit(c)).fold(1.0f64, f64::min);
        let sem = std::iter::once(1.0 - (s - all_sub).abs())
            .chain(
                tm.agreements
                    .iter()
                    .map(|&(a, b)| 1.0 - (unit(a) - unit(b)).abs()),
            )
            .chain(tm.distractors.iter().map(|&c| 1.0 - unit(c)));
        let semantic = mean(&mut { sem }).unwrap_or(0.0);

        // S_physical: goal-atom margins squashed to [0, 1], joint and contact progress.
        let phys = tm
            .margins
            .iter()
            .filter_map(|&(c, scale)| real(c).map(|m| 0.5 + 0.5 * (m / scale).tanh()))
            .chain(tm.progress.iter().map(|&c| unit(c)));
        let physical = mean(&mut { phys }).unwrap_or(0.0);

        let uncertainty = unit(tm.uncertainty);
        let total = task + w.lambda_s * semantic + w.lambda_p * physical - w.lambda_u * uncertainty;
        Score {
            task,
            semantic,
            physical,
            uncertainty,
            total,
        }
    }

    /// Label and score every lane of `batch` against `s0`.
    pub fn score_batch(&self, s0: &WorldState, batch: &StateBatch) -> Vec<Score> {
        let mut regs = Registers::new();
        let mut ev = EventBatch::default();
        let mut out = Vec::new();
        self.score_batch_into(s0, batch, &mut regs, &mut ev, &mut out);
        out
    }

    /// [`Verifier::score_batch`] into caller-owned buffers.
    pub fn score_batch_into(
        &self,
        s0: &WorldState,
        batch: &StateBatch,
        regs: &mut Registers,
        ev: &mut EventBatch,
        out: &mut Vec<Score>,
    ) {
        self.labels_into(s0, batch, regs, ev);
        self.score_events(ev, out);
    }

    /// Score every lane of an event batch (labelled, or written by an event predictor in this
    /// schema's channel order) into `out`.
    pub fn score_events(&self, ev: &EventBatch, out: &mut Vec<Score>) {
        out.clear();
        let mut lane = vec![0.0; ev.channels];
        for i in 0..ev.lanes {
            for (c, x) in lane.iter_mut().enumerate() {
                *x = ev.get(c, i);
            }
            out.push(self.score(&lane));
        }
    }
}

/// The joint event of `open`/`close`/`turnon`/`turnoff x`, when `x` has a class test and joints.
fn joint_event(layout: &Layout, p: Primitive, x: Slot) -> Option<JointEvent> {
    let e = layout.entity(x);
    let class = e.joint_class?;
    let joints = e.joints.clone().filter(|j| !j.is_empty())?;
    let Channels::Articulation(which) = p.def().channels else {
        return None;
    };
    let (test, all) = which.test(&class)?;
    let sigma = match test.cmp {
        Cmp::Lt => -1.0,
        Cmp::Gt | Cmp::Ge => 1.0,
    };
    Some(JointEvent {
        joints,
        sigma,
        test,
        all,
    })
}

/// Progress of lane `i`'s joints toward the class threshold: 1 where the test passes, else
/// σ(q − q₀) / σ(c − q₀) clamped to [0, 1]; max over joints (any) or min (all).
fn joint_progress(je: &JointEvent, s0: &WorldState, batch: &StateBatch, i: usize) -> f64 {
    let mut acc: Option<f64> = None;
    for &j in &je.joints {
        let (Some(q0), Some(q)) = (s0.joint(j), batch.joint(i, j)) else {
            return f64::NAN;
        };
        let pass = evwm_stdlib::kernels::joints::test(&je.test, q).truth == Truth::True;
        let span = je.sigma * (je.test.value - q0);
        let p = if pass {
            1.0
        } else if span > 0.0 {
            (je.sigma * (q - q0) / span).clamp(0.0, 1.0)
        } else {
            0.0
        };
        acc = Some(match acc {
            None => p,
            Some(a) if je.all => a.min(p),
            Some(a) => a.max(p),
        });
    }
    acc.unwrap_or(f64::NAN)
}

/// The contact an `On`/`In` atom requires under `profile`, if any: `On` to a body needs the
/// body, `On` to a site on a parent needs the parent (`strict`: a zone needs its table).
fn required_contact(
    layout: &Layout,
    profile: Profile,
    p: Primitive,
    x: Slot,
    t: Slot,
) -> Option<Slot> {
    let et = layout.entity(t);
    match (p, et.role) {
        (Primitive::On, Role::Body) => Some(t),
        (Primitive::On, Role::Site) => {
            match evwm_stdlib::kernels::geom::site_contact(layout, profile, x, t) {
                evwm_stdlib::kernels::geom::SiteContact::With(c) => Some(c),
                _ => None,
            }
        }
        (Primitive::In, Role::Body) => Some(t),
        _ => None,
    }
}
