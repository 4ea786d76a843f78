//! Predicate-level skills on the tabletop, and the goal compiler that composes them.
//!
//! A [`Skill`] is parameterised by the goal atom's arguments (which object, which place, which
//! drawer); its precondition and postcondition are literals over the stdlib's predicates,
//! judged by the spec's compiled verifier ([`Judge`]) on the frame the simulator emits. Each
//! runs as a stateless feedback controller on the true state (`expert.rs`; **privileged**, as a
//! scripted expert may be).
//!
//! The planner ([`Tabletop::plan_from`]) takes the goal's disjunctive normal form
//! (`plan::goal_branches`), maps each literal not yet true to the skill achieving it (or
//! refuses, naming the atom and the reason), adds skills for preconditions that are false,
//! and orders the skills: a skill before one whose precondition it achieves, after one whose
//! precondition it would undo, the support before the supported, fixtures' joints before
//! objects placed on them. A disjunction is planned branch by branch and the shortest plan
//! wins. Free parameters (the placement point inside the target region's box, the point an
//! object is moved to when it must leave a region) are sampled when the skill starts and
//! scored on a cloned state — the object put at the candidate, the world stepped, the literal's
//! margin read from the verifier — before executing. A skill whose postcondition is not
//! reached within its budget, or a goal literal found false once the plan is done, re-plans
//! from the current state, at most [`MAX_RETRIES`] times; each retry is recorded.

use super::*;
use crate::plan::{refuse, Literal, Plan, PlanError, PlanStep, Retry};
use crate::Scripted;
use evwm_stdlib::{Profile, Truth};
use evwm_verify::eval::Interpreter;

/// Re-plans allowed per episode.
pub const MAX_RETRIES: usize = 3;
/// Candidates scored per free parameter.
pub const CANDIDATES: usize = 5;

/// Where an object goes.
#[derive(Clone, Debug, PartialEq)]
pub enum Place {
    /// On another object (a plate's top, a bowl's base plate).
    OnObject(usize),
    /// A site of the spec (index into `TabletopSpec::sites`): a table zone, the stove's cook
    /// region, the cabinet's top side, the rack's top region.
    Site(usize),
    /// Into drawer `k`'s tray (0 bottom, 1 middle, 2 top).
    Drawer(usize),
    /// A point on the table (x, y).
    Table(f64, f64),
    /// Anywhere on the table outside the target literal's region (resolved to a
    /// [`Place::Table`] point when the skill starts).
    Away,
    /// A table point clear of drawer `k`'s footprint when it is pulled out to its stop
    /// (resolved to a [`Place::Table`] point when the skill starts): where an object that
    /// an opening drawer would push, or that would lie under it, is set down before the drawer
    /// is opened.
    ClearOf(usize),
    /// Out over the table's edge, so that a disc wider than the gripper overhangs it and its
    /// rim can be pinched from the side (the edge and the point are
    /// [`Tabletop::edge_target`]'s, from the object's current position).
    Edge,
}

impl Place {
    /// The name of a place still to be resolved ([`Place::ClearOf`]).
    fn label(&self, sp: &TabletopSpec) -> String {
        match self {
            Place::ClearOf(k) => format!(
                "a table point clear of {}_{}_drawer",
                sp.cabinet.0, LEVELS[*k].0
            ),
            Place::Edge => "an overhang off the table's edge".into(),
            _ => String::new(),
        }
    }
}

/// A skill, by the atom's arguments.
#[derive(Clone, Debug, PartialEq)]
pub enum Skill {
    /// Grasp object `obj` and set it down at `place`.
    PickPlace { obj: usize, place: Place },
    /// Push object `obj` (the plate) across the table to `place` (a zone or a point).
    Push { obj: usize, place: Place },
    /// Open or close drawer `k` by its handle.
    Drawer { k: usize, open: bool },
    /// Turn the stove's knob on or off.
    Knob { on: bool },
}

/// A planned skill: what it achieves, what it needs, its budget.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    pub skill: Skill,
    pub target: Literal,
    pub pre: Vec<Literal>,
    pub budget: usize,
}

/// A skill's parameters, chosen when it starts.
#[derive(Clone, Debug, PartialEq)]
pub struct Params {
    pub place: Option<Place>,
    pub off: [f64; 2],
}

/// The spec's compiled verifier, bound to the tabletop's scene.
pub struct Judge {
    interp: Option<Interpreter<'static>>,
}

impl Judge {
    pub fn empty() -> Judge {
        Judge { interp: None }
    }
    pub fn new(g: &'static Graph, scene: &Scene) -> Judge {
        Judge {
            interp: Some(Interpreter::new(g, Some(scene))),
        }
    }
    /// Each literal's margin on `frame` (positive iff it holds; −∞ when unknown).
    pub fn margins(&self, frame: &Frame, lits: &[Literal]) -> Vec<f64> {
        let Some(i) = &self.interp else {
            return vec![f64::NEG_INFINITY; lits.len()];
        };
        let st = i.state(frame);
        lits.iter()
            .map(|l| {
                let e = match l.atom {
                    Some(a) => i.atom(&st, Profile::Libero, a),
                    None => {
                        let args: Vec<&str> = l.args.iter().map(String::as_str).collect();
                        i.atom_by_names(&st, Profile::Libero, &l.predicate, &args)
                            .unwrap_or(evwm_stdlib::Eval::UNKNOWN)
                    }
                };
                let e = if l.positive {
                    e
                } else {
                    evwm_verify::eval::not(e)
                };
                match e.truth {
                    Truth::True => e.margin.max(1e-9),
                    Truth::False => e.margin.min(-1e-9),
                    Truth::Unknown => f64::NEG_INFINITY,
                }
            })
            .collect()
    }
    pub fn holds(&self, frame: &Frame, l: &Literal) -> bool {
        self.margins(frame, std::slice::from_ref(l))[0] > 0.0
    }
}

/// The executor's memory for one episode.
#[derive(Clone, Debug)]
pub struct TabletopExpert {
    /// The goal branch being planned for.
    goal: Vec<Literal>,
    steps: Vec<Step>,
    cur: usize,
    params: Option<Params>,
    /// Steps spent in the current skill.
    t: usize,
    step: u64,
    retries: Vec<Retry>,
    rng: Rng,
    error: Option<PlanError>,
    /// Consecutive steps the literal being worked on (or, once the plan is done, some goal
    /// literal) has been false: contact-based atoms flicker for a step or two, and only a
    /// literal false for [`FALSE_STEPS`] steps counts as failed.
    false_for: usize,
    /// The last finished skill and its parameters: once the plan is done its controller keeps
    /// running (it backs off, and takes hold again when its own test fails: a drawer that
    /// crept back is pulled again).
    last: Option<(Step, Params)>,
}

/// Steps a literal must stay false before a re-plan.
pub const FALSE_STEPS: usize = 10;

impl Skill {
    /// The name the plan and the log show.
    pub fn name(&self, sp: &TabletopSpec) -> String {
        let obj = |i: &usize| sp.objects[*i].name.clone();
        let place = |p: &Place| match p {
            Place::OnObject(j) => obj(j),
            Place::Site(i) => sp.sites[*i].name.clone(),
            Place::Drawer(k) => format!("{}_{}_drawer", sp.cabinet.0, LEVELS[*k].0),
            Place::Table(x, y) => format!("table ({x:.3}, {y:.3})"),
            Place::Away => "a free table point".into(),
            Place::ClearOf(_) | Place::Edge => p.label(sp),
        };
        match self {
            Skill::PickPlace { obj: o, place: p } => {
                format!("pick_place({} -> {})", obj(o), place(p))
            }
            Skill::Push { obj: o, place: p } => format!("push({} -> {})", obj(o), place(p)),
            Skill::Drawer { k, open } => format!(
                "{}_drawer({}_{})",
                if *open { "open" } else { "close" },
                sp.cabinet.0,
                LEVELS[*k].0
            ),
            Skill::Knob { on } => {
                format!("turn_{}({})", if *on { "on" } else { "off" }, sp.stove.0)
            }
        }
    }
    fn budget(&self) -> usize {
        match self {
            Skill::PickPlace { .. } | Skill::Push { .. } => 150,
            Skill::Drawer { .. } => 110,
            Skill::Knob { .. } => 100,
        }
    }
    /// The object it moves, if any.
    fn moves(&self) -> Option<usize> {
        match self {
            Skill::PickPlace { obj, .. } | Skill::Push { obj, .. } => Some(*obj),
            _ => None,
        }
    }
}

fn sp_name(t: &Tabletop, obj: usize) -> String {
    t.spec.objects[obj].name.clone()
}

fn lit(positive: bool, pred: &str, args: &[&str]) -> Literal {
    Literal::new(positive, pred, args)
}

/// The table's top as the gripper reaches it (x, y): what a placement must lie in.
const REACH: [f64; 4] = [-0.45, -0.5, 0.3, 0.5];

impl Tabletop {
    fn obj_index(&self, name: &str) -> Option<usize> {
        self.spec.objects.iter().position(|o| o.name == name)
    }
    fn site_index(&self, name: &str) -> Option<usize> {
        self.spec.sites.iter().position(|s| s.name == name)
    }
    pub(super) fn cat(&self, i: usize) -> &str {
        &self.spec.objects[i].category
    }
    /// The drawer a region of the cabinet rides on.
    fn drawer_of(&self, name: &str) -> Option<usize> {
        match self.site_index(name).map(|i| &self.spec.sites[i].kind) {
            Some(SiteKind::Fixture {
                parent,
                drawer: Some(k),
                ..
            }) if *parent == self.spec.cabinet.0 => Some(*k),
            _ => None,
        }
    }
    /// The spec's region on drawer `k`, if it declares one.
    fn drawer_region(&self, k: usize) -> Option<&str> {
        self.spec.sites.iter().find_map(|s| match &s.kind {
            SiteKind::Fixture {
                parent,
                drawer: Some(j),
                ..
            } if *parent == self.spec.cabinet.0 && *j == k => Some(s.name.as_str()),
            _ => None,
        })
    }
    /// The rack's tilted site in the rack's frame, when `place` is the rack's top region.
    pub(super) fn rack_site(&self, place: &Place) -> Option<Iso> {
        match place {
            Place::Site(i) => match &self.spec.sites[*i].kind {
                SiteKind::Fixture { parent, local, .. } if *parent == self.spec.rack.0 => {
                    Some(*local)
                }
                _ => None,
            },
            _ => None,
        }
    }
    /// "Drawers above `k` closed": the gripper's palm passes under the handle above, and an
    /// open drawer above hangs over the one below.
    fn drawers_above_closed(&self, k: usize) -> Vec<Literal> {
        (k + 1..LEVELS.len())
            .filter_map(|j| self.drawer_region(j))
            .map(|r| lit(false, "open", &[r]))
            .collect()
    }
    /// "Nothing else on `y`".
    fn clear(&self, y: usize, except: Option<usize>) -> Vec<Literal> {
        let yn = self.spec.objects[y].name.as_str();
        (0..self.spec.objects.len())
            .filter(|&z| z != y && Some(z) != except)
            .map(|z| lit(false, "on", &[self.spec.objects[z].name.as_str(), yn]))
            .collect()
    }

    /// The skill that achieves literal `l`, with its preconditions, or why none does.
    pub fn achiever(&self, l: &Literal) -> Result<(Skill, Vec<Literal>), PlanError> {
        let sp = &self.spec;
        let a = l.args.first().map(String::as_str).unwrap_or("");
        let b = l.args.get(1).map(String::as_str).unwrap_or("");
        let no = |reason: String| refuse(l, reason);
        match (l.predicate.as_str(), l.positive, l.args.len()) {
            ("on" | "in", true, 2) => {
                let Some(x) = self.obj_index(a) else {
                    return no(format!("`{a}` is a fixture; no skill moves fixtures"));
                };
                let mut pre = self.clear(x, None);
                let place = if let Some(j) = self.obj_index(b) {
                    if j == x {
                        return no(format!("contradictory: `{a}` cannot be on itself"));
                    }
                    if !matches!(self.cat(j), "plate" | "akita_black_bowl") {
                        return no(format!(
                            "`{b}` ({}) has no flat top to set things on; the supports are plates and bowls",
                            self.cat(j)
                        ));
                    }
                    if self.cat(x) == "wine_bottle" {
                        return no(format!(
                            "the wine bottle stands only on the rack or a flat fixture top, not on `{b}`"
                        ));
                    }
                    pre.extend(self.clear(j, Some(x)));
                    Place::OnObject(j)
                } else if let Some(k) = self.drawer_of(b) {
                    if let Some(r) = self.drawer_region(k) {
                        pre.push(lit(true, "open", &[r]));
                    }
                    pre.extend(self.drawers_above_closed(k));
                    Place::Drawer(k)
                } else if let Some(i) = self.site_index(b) {
                    match &sp.sites[i].kind {
                        SiteKind::Zone(r) => {
                            if r[0] < REACH[0]
                                || r[1] < REACH[1]
                                || r[2] > REACH[2]
                                || r[3] > REACH[3]
                            {
                                return no(format!(
                                    "the region (x {:.2}..{:.2}, y {:.2}..{:.2}) lies outside the \
                                     gripper's reach (x {:.2}..{:.2}, y {:.2}..{:.2})",
                                    r[0], r[2], r[1], r[3], REACH[0], REACH[2], REACH[1], REACH[3]
                                ));
                            }
                        }
                        SiteKind::Fixture { parent, .. } => {
                            if *parent == sp.rack.0 && self.cat(x) != "wine_bottle" {
                                return no(format!(
                                    "only the wine bottle fits the rack's tilted top region, not `{a}`"
                                ));
                            }
                        }
                    }
                    Place::Site(i)
                } else {
                    return no(format!(
                        "`{b}` is neither an object nor a region this scene has a site for \
                         (name one of a fixture's regions)"
                    ));
                };
                if self.lifted_by_rim(x) {
                    return match place {
                        Place::Site(i) if matches!(sp.sites[i].kind, SiteKind::Zone(_)) => {
                            Ok((Skill::Push { obj: x, place }, self.clear(x, None)))
                        }
                        // Pushed out over the table's edge first (`plan_branch`), then lifted
                        // by its rim.
                        _ if self.rim_top(&place) => Ok((Skill::PickPlace { obj: x, place }, pre)),
                        _ => no(format!(
                            "the plate (14 cm across, wider than the gripper's 9 cm opening) \
                             is only pushed across the table into a table zone, or lifted by \
                             its rim over the table's edge onto a fixture top with free sides \
                             (the cabinet's top side); no skill sets it on `{b}`"
                        )),
                    };
                }
                if self.cat(x) == "wine_bottle" && matches!(place, Place::Drawer(_)) {
                    return no(
                        "the wine bottle (28 cm) does not fit under a drawer's front".into(),
                    );
                }
                Ok((Skill::PickPlace { obj: x, place }, pre))
            }
            ("on" | "in", false, 2) => {
                let Some(x) = self.obj_index(a) else {
                    return no(format!("`{a}` is a fixture; no skill moves fixtures"));
                };
                let mut pre = self.clear(x, None);
                if self.cat(x) == "plate" {
                    return Ok((
                        Skill::Push {
                            obj: x,
                            place: Place::Away,
                        },
                        pre,
                    ));
                }
                // Taking it out of an open drawer needs the drawers above closed, as putting it in.
                if let Some(k) = self.drawer_of(b) {
                    pre.extend(self.drawers_above_closed(k));
                }
                Ok((
                    Skill::PickPlace {
                        obj: x,
                        place: Place::Away,
                    },
                    pre,
                ))
            }
            (p @ ("open" | "close"), pos, 1) => {
                let Some(k) = self.drawer_of(a) else {
                    return no(format!(
                        "no skill opens or closes `{a}`: the skills work the cabinet's drawers \
                         by their regions (`{}_top_region`, ...)",
                        sp.cabinet.0
                    ));
                };
                let open = (p == "open") == pos;
                Ok((Skill::Drawer { k, open }, self.drawers_above_closed(k)))
            }
            (p @ ("turnon" | "turnoff"), pos, 1) => {
                let on_stove = a == sp.stove.0
                    || self.site_index(a).is_some_and(|i| {
                        matches!(&sp.sites[i].kind, SiteKind::Fixture { parent, .. } if *parent == sp.stove.0)
                    });
                if !on_stove {
                    return no(format!(
                        "no skill switches `{a}`: the stove's knob is the one switch"
                    ));
                }
                Ok((
                    Skill::Knob {
                        on: (p == "turnon") == pos,
                    },
                    vec![],
                ))
            }
            (p, _, _) => no(format!(
                "no skill achieves `{p}`: the tabletop's skills achieve on, in, open, close, \
                 turnon and turnoff (and their negations)"
            )),
        }
    }

    /// Contradictions inside one conjunction.
    fn contradictions(&self, lits: &[Literal]) -> Result<(), PlanError> {
        for (i, l) in lits.iter().enumerate() {
            for m in &lits[i + 1..] {
                if l.same_atom(m) && l.positive != m.positive {
                    return refuse(l, format!("contradictory: the goal also asks for {m}"));
                }
                let pair = |x: &str, y: &str| {
                    (l.predicate == x && m.predicate == y) || (l.predicate == y && m.predicate == x)
                };
                if l.positive
                    && m.positive
                    && l.args == m.args
                    && (pair("open", "close") || pair("turnon", "turnoff"))
                {
                    return refuse(l, format!("contradictory: the goal also asks for {m}"));
                }
                let place = |p: &str| p == "on" || p == "in";
                if l.positive
                    && m.positive
                    && place(&l.predicate)
                    && place(&m.predicate)
                    && l.args[0] == m.args[0]
                    && l.args[1] != m.args[1]
                {
                    let rect = |n: &str| match self.site_index(n).map(|i| &self.spec.sites[i].kind)
                    {
                        Some(SiteKind::Zone(r)) => Some(*r),
                        _ => None,
                    };
                    let overlap = match (rect(&l.args[1]), rect(&m.args[1])) {
                        (Some(a), Some(b)) => {
                            a[0] <= b[2] && b[0] <= a[2] && a[1] <= b[3] && b[1] <= a[3]
                        }
                        _ => false,
                    };
                    if !overlap {
                        return refuse(
                            l,
                            format!(
                                "contradictory: `{}` cannot also satisfy {m} (one object, two places)",
                                l.args[0]
                            ),
                        );
                    }
                }
            }
        }
        Ok(())
    }

    /// Plan one conjunction from state `s` (with `fresh`, every goal literal counts as false:
    /// the plan a whole episode may need).
    fn plan_branch(
        &self,
        s: &TabletopState,
        lits: &[Literal],
        fresh: bool,
    ) -> Result<(Vec<Step>, Vec<Literal>), PlanError> {
        self.contradictions(lits)?;
        let frame = self.frame(s);
        let now = |ls: &[Literal]| self.judge.margins(&frame, ls);
        let truth = now(lits);
        let mut steps: Vec<Step> = Vec::new();
        let mut satisfied = Vec::new();
        for (l, m) in lits.iter().zip(&truth) {
            let (skill, pre) = self.achiever(l)?;
            if !fresh && *m > 0.0 {
                satisfied.push(l.clone());
                continue;
            }
            steps.push(Step {
                budget: skill.budget(),
                skill,
                target: l.clone(),
                pre,
            });
        }
        // Preconditions that are false now and that no planned skill achieves: plan them too
        // (two levels deep).
        for _ in 0..2 {
            let mut added = Vec::new();
            for st in &steps {
                let pm = now(&st.pre);
                for (p, m) in st.pre.iter().zip(pm) {
                    let planned = steps.iter().chain(&added).any(|o: &Step| o.target == *p);
                    if m > 0.0 || planned {
                        continue;
                    }
                    let (skill, pre) = self.achiever(p).map_err(|e| PlanError {
                        atom: st.target.to_string(),
                        reason: format!("its precondition {p} cannot be achieved: {}", e.reason),
                    })?;
                    added.push(Step {
                        budget: skill.budget(),
                        skill,
                        target: p.clone(),
                        pre,
                    });
                }
            }
            if added.is_empty() {
                break;
            }
            steps.extend(added);
        }
        // An object going into a drawer that is still to be opened, and that lies where the
        // drawer, pulled out, would push it or hang over it: set it down clear of the
        // drawer's footprint first (reaching it under or beside an open drawer rams the
        // drawer's front and pushes it back in), unless it is a bowl the open drawer passes
        // over and the palm slides out from under it (the top drawer's case,
        // [`Tabletop::bowl_slides_out_under`]). Its target, that the object is not in the
        // drawer, holds throughout; the step ends once the object rests clear
        // ([`Tabletop::cleared`]), and the opening waits for it (the literal is added to the
        // opening's preconditions, which orders it first).
        // So too an object that only stands in the way of a drawer to be opened, if the
        // drawer would shove it (the bowl before the bottom drawer, when the cheese goes in):
        // not one lower than the drawer's bottom (the plate), nor one the gripper cannot lift
        // from above.
        let mut clears = Vec::new();
        let opened: Vec<usize> = steps
            .iter()
            .filter_map(|st| match st.skill {
                Skill::Drawer { k, open: true } => Some(k),
                _ => None,
            })
            .collect();
        for k in opened {
            for obj in 0..self.spec.objects.len() {
                if !self.in_drawer_way(s, obj, k) {
                    continue;
                }
                let goes_in = steps.iter().any(|o| {
                    o.skill
                        == Skill::PickPlace {
                            obj,
                            place: Place::Drawer(k),
                        }
                });
                let left = if goes_in {
                    self.bowl_slides_out_under(s, obj, k)
                } else {
                    self.lifted_by_rim(obj)
                        || self.object_top(s, obj)
                            < self.drawer_box_at(s, k, DRAWER_RANGE[0]).1 + 0.005
                };
                if left {
                    continue;
                }
                let Some(region) = self.drawer_region(k) else {
                    continue;
                };
                let skill = Skill::PickPlace {
                    obj,
                    place: Place::ClearOf(k),
                };
                clears.push((
                    k,
                    Step {
                        budget: skill.budget(),
                        skill,
                        target: lit(false, "in", &[&sp_name(self, obj), region]),
                        pre: self.clear(obj, None),
                    },
                ));
            }
        }
        for (k, c) in clears {
            for st in steps.iter_mut() {
                if st.skill == (Skill::Drawer { k, open: true }) {
                    st.pre.push(c.target.clone());
                }
            }
            steps.push(c);
        }
        // A disc wider than the gripper going onto a fixture top, resting on the table
        // without overhanging its edge: pushed out over the edge first, so that its rim can be
        // pinched from the side. Its target, that the disc is not yet where it goes, holds
        // throughout; the step ends once the disc overhangs the edge ([`Tabletop::cleared`]),
        // and the lift waits for it (the literal is added to the lift's preconditions, which
        // orders it first).
        let mut edges = Vec::new();
        for (i, st) in steps.iter().enumerate() {
            let Skill::PickPlace { obj, ref place } = st.skill else {
                continue;
            };
            if !self.lifted_by_rim(obj)
                || !self.rim_top(place)
                || s.held() == Some(Held::Object(obj))
                || self.table_overhang(s, obj).is_some()
            {
                continue;
            }
            let skill = Skill::Push {
                obj,
                place: Place::Edge,
            };
            edges.push((
                i,
                Step {
                    budget: skill.budget(),
                    skill,
                    target: st.target.negate(),
                    pre: self.clear(obj, None),
                },
            ));
        }
        for (i, e) in edges {
            steps[i].pre.push(e.target.clone());
            steps.push(e);
        }
        Ok((self.order(steps)?, satisfied))
    }

    /// Order skills: a before b when a achieves a precondition of b, after b when a would undo
    /// one of b's, the support before the supported, a fixture's joints before objects set on
    /// it. A cycle is a contradiction.
    fn order(&self, steps: Vec<Step>) -> Result<Vec<Step>, PlanError> {
        let n = steps.len();
        let mut before = vec![vec![false; n]; n];
        let fixture_of_place = |p: &Place| -> Option<&str> {
            match p {
                Place::Drawer(_) => Some(self.spec.cabinet.0.as_str()),
                Place::Site(i) => match &self.spec.sites[*i].kind {
                    SiteKind::Fixture { parent, .. } => Some(parent.as_str()),
                    SiteKind::Zone(_) => None,
                },
                _ => None,
            }
        };
        for (i, a) in steps.iter().enumerate() {
            for (j, b) in steps.iter().enumerate() {
                if i == j {
                    continue;
                }
                if b.pre.contains(&a.target) {
                    before[i][j] = true;
                }
                if b.pre.contains(&a.target.negate()) {
                    before[j][i] = true;
                }
                // The support before the supported.
                if let (
                    Some(y),
                    Skill::PickPlace {
                        place: Place::OnObject(z),
                        ..
                    },
                ) = (a.skill.moves(), &b.skill)
                {
                    if y == *z {
                        before[i][j] = true;
                    }
                }
                // Fixtures' joints before objects on them.
                let joint_fixture = match &a.skill {
                    Skill::Drawer { .. } => Some(self.spec.cabinet.0.as_str()),
                    Skill::Knob { .. } => Some(self.spec.stove.0.as_str()),
                    _ => None,
                };
                let placed_on = match &b.skill {
                    Skill::PickPlace { place, .. } | Skill::Push { place, .. } => {
                        fixture_of_place(place)
                    }
                    _ => None,
                };
                if joint_fixture.is_some() && joint_fixture == placed_on && !before[j][i] {
                    before[i][j] = true;
                }
            }
        }
        // Kahn's algorithm, stable (the goal's order among unconstrained skills).
        let mut done = vec![false; n];
        let mut out = Vec::new();
        while out.len() < n {
            let next =
                (0..n).find(|&j| !done[j] && (0..n).all(|i| done[i] || !before[i][j] || i == j));
            let Some(j) = next else {
                let left: Vec<String> = (0..n)
                    .filter(|&j| !done[j])
                    .map(|j| steps[j].target.to_string())
                    .collect();
                return refuse(
                    &left[0],
                    format!(
                        "contradictory: the skills for {} each need another done first",
                        left.join(", ")
                    ),
                );
            };
            done[j] = true;
            out.push(steps[j].clone());
        }
        Ok(out)
    }

    /// Plan the goal from state `s`: each branch of its normal form, the shortest plan that
    /// exists (its branch index and count), or the first branch's refusal.
    pub fn plan_from(
        &self,
        s: &TabletopState,
        fresh: bool,
    ) -> Result<(Vec<Literal>, Vec<Step>, Vec<Literal>, (usize, usize)), PlanError> {
        let branches = self.spec.goal.clone()?;
        let mut best: Option<(Vec<Literal>, Vec<Step>, Vec<Literal>, usize)> = None;
        let mut first_err = None;
        for (bi, b) in branches.iter().enumerate() {
            match self.plan_branch(s, b, fresh) {
                Ok((st, sat)) => {
                    if best.as_ref().is_none_or(|x| st.len() < x.1.len()) {
                        best = Some((b.clone(), st, sat, bi));
                    }
                }
                Err(e) => {
                    first_err.get_or_insert(e);
                }
            }
        }
        match best {
            Some((g, st, sat, bi)) => Ok((g, st, sat, (bi, branches.len()))),
            None => Err(first_err.unwrap_or(PlanError {
                atom: "(goal)".into(),
                reason: "no branch can be planned".into(),
            })),
        }
    }

    /// The episode length a plan from seed 0's start needs, every goal literal counted as
    /// false (150, the LIBERO horizon, when the goal has no plan).
    pub(super) fn default_steps_from_plan(&self) -> usize {
        let s = self.reset(0);
        match self.plan_from(&s, true) {
            Ok((_, steps, _, _)) if !steps.is_empty() => {
                self.to_plan(&steps, vec![], (0, 1), 0.0).steps_needed()
            }
            _ => 150,
        }
    }

    fn to_plan(
        &self,
        steps: &[Step],
        sat: Vec<Literal>,
        branch: (usize, usize),
        secs: f64,
    ) -> Plan {
        Plan {
            steps: steps
                .iter()
                .map(|st| PlanStep {
                    skill: st.skill.name(&self.spec),
                    target: st.target.to_string(),
                    pre: st.pre.iter().map(|p| p.to_string()).collect(),
                    budget: st.budget,
                })
                .collect(),
            satisfied: sat.iter().map(|l| l.to_string()).collect(),
            branch,
            seconds: secs,
        }
    }

    // ---- parameters: sampled, scored on a cloned state ----

    /// Put object `obj` at `at` on a clone of `s` (gripper parked out of the way, nothing
    /// held), let the world settle, and read the literal's margin; a candidate the object does
    /// not stay at (it collided, fell off) scores 1 lower.
    pub fn try_placement(&self, s: &TabletopState, obj: usize, at: Iso, l: &Literal) -> f64 {
        let mut c = s.clone();
        if let Some((_, j)) = c.grasp.take() {
            c.physics.world.remove_impulse_joint(j);
        }
        let park = Iso::at([GRIPPER_START[0], GRIPPER_START[1], 1.6]);
        c.physics.set_pose(c.gripper, park.p, wxyz(&park.q));
        c.goal = park;
        c.physics.set_pose(c.objects[obj], at.p, wxyz(&at.q));
        for _ in 0..30 {
            c.servo();
            c.physics.step();
        }
        let m = self.judge.margins(&self.frame(&c), std::slice::from_ref(l))[0];
        let moved = norm(sub(c.object(obj).p, at.p));
        m - if moved > 0.015 { 1.0 } else { 0.0 }
    }

    /// The resting pose of object `obj` at `place` with offset `off` (its current yaw; the
    /// bottle as its placing controller sets it down).
    fn resting_pose(&self, s: &TabletopState, obj: usize, place: &Place, off: [f64; 2]) -> Iso {
        if self.cat(obj) == "wine_bottle" {
            return self.place_target(s, place, off, 0.001).0;
        }
        let q = yaw(yaw_of(s.object(obj).q));
        Iso::new(self.rest_point(s, obj, place, off, 0.001), q)
    }

    /// Choose a starting skill's parameters on clones of `s`.
    fn choose(&self, s: &TabletopState, st: &Step, rng: &mut Rng) -> Params {
        let (obj, place) = match &st.skill {
            Skill::PickPlace { obj, place } | Skill::Push { obj, place } => (*obj, place.clone()),
            _ => {
                return Params {
                    place: None,
                    off: [0.0; 2],
                }
            }
        };
        // The edge a disc is pushed out over, and the side of a top it is set down at, follow
        // from where it is ([`Tabletop::edge_target`], [`Tabletop::rim_expert`]).
        if place == Place::Edge || (self.lifted_by_rim(obj) && self.rim_top(&place)) {
            return Params {
                place: Some(place),
                off: [0.0; 2],
            };
        }
        let mut best = (f64::NEG_INFINITY, place.clone(), [0.0; 2]);
        let push = matches!(st.skill, Skill::Push { .. });
        let consider = |p: Place, off: [f64; 2], best: &mut (f64, Place, [f64; 2])| {
            let at = self.resting_pose(s, obj, &p, off);
            let mut score = self.try_placement(s, obj, at, &st.target);
            // (Not the points clear of a drawer's way: those are few, and scored by what
            // the drawer leaves free.)
            let on_table = match &p {
                Place::Table(..) => place == Place::Away,
                Place::Site(i) => matches!(self.spec.sites[*i].kind, SiteKind::Zone(_)),
                _ => false,
            };
            if push || on_table {
                // A point on the table where the object's footprint would meet another
                // object or a fixture scores lower: pushed there, it shoves that one on and,
                // once it jams, rides up onto it; set down there, it lands on it (the bowl
                // set down on the bottle's base, 24 mm deep). The settling on a clone does
                // not see it: what is set down on another's edge is pushed off it, not moved
                // 1.5 cm itself.
                score -= self.push_crowding(s, obj, [at.p[0], at.p[1]]);
            }
            // The centre (first candidate) keeps its place unless another beats it clearly.
            if score > best.0 + 0.002 {
                *best = (score, p, off);
            }
        };
        if let Place::ClearOf(_) = place {
            // Points 10 to 22 cm away in sampled directions, clear of every drawer's footprint
            // pulled out, inside the reach; the physics scores them (a point where the object
            // would land on another or fall off scores lower).
            let p = s.object(obj).p;
            for k in 0..CANDIDATES * 4 {
                let a = rng.uniform(-PI, PI);
                let d = 0.10 + 0.04 * (k % 4) as f64;
                let (x, y) = (p[0] + d * a.cos(), p[1] + d * a.sin());
                let r = self.footprint_radius(obj);
                if x - r < REACH[0] || x + r > REACH[2] || y - r < REACH[1] || y + r > REACH[3] {
                    continue;
                }
                if (0..LEVELS.len()).any(|j| self.drawer_way_distance(s, [x, y], j) < r + 0.03) {
                    continue;
                }
                consider(Place::Table(x, y), [0.0; 2], &mut best);
            }
            if best.0 == f64::NEG_INFINITY {
                best.1 = Place::Table(p[0], p[1]);
            }
        } else if place == Place::Away {
            let p = s.object(obj).p;
            for k in 0..CANDIDATES * 2 {
                let a = rng.uniform(-PI, PI);
                let d = if k % 2 == 0 { 0.08 } else { 0.12 };
                let (x, y) = (p[0] + d * a.cos(), p[1] + d * a.sin());
                if x < REACH[0] || x > REACH[2] || y < REACH[1] || y > REACH[3] {
                    continue;
                }
                consider(Place::Table(x, y), [0.0; 2], &mut best);
            }
            if best.0 == f64::NEG_INFINITY {
                best.1 = Place::Table(p[0] - 0.1, p[1]);
            }
        } else {
            // Offsets inside the target's box, the centre first.
            let r = match &place {
                Place::Site(i) => match &self.spec.sites[*i].kind {
                    SiteKind::Zone(z) => {
                        ((z[2] - z[0]).min(z[3] - z[1]) / 2.0 - 0.01).clamp(0.0, 0.02)
                    }
                    SiteKind::Fixture { half, .. } => {
                        (half[0].min(half[1]) - 0.05).clamp(0.0, 0.015)
                    }
                },
                Place::Drawer(_) | Place::OnObject(_) => 0.008,
                _ => 0.0,
            };
            consider(place.clone(), [0.0; 2], &mut best);
            let zone = match &place {
                Place::Site(i) => match &self.spec.sites[*i].kind {
                    SiteKind::Zone(z) => Some(*z),
                    _ => None,
                },
                _ => None,
            };
            if let (true, Some(z)) = (push, zone) {
                // A push into a zone: a 5 × 5 grid over the zone, its points 1.5 cm inside
                // the zone's edges (the push ends 1 cm inside them).
                let h = [
                    ((z[2] - z[0]) / 2.0 - 0.015).max(0.0),
                    ((z[3] - z[1]) / 2.0 - 0.015).max(0.0),
                ];
                for i in 0..5 {
                    for j in 0..5 {
                        if i == 2 && j == 2 {
                            continue;
                        }
                        let f = |k: usize| k as f64 / 2.0 - 1.0;
                        consider(place.clone(), [f(i) * h[0], f(j) * h[1]], &mut best);
                    }
                }
            } else if r > 0.0 {
                for _ in 1..CANDIDATES {
                    let off = [rng.uniform(-r, r), rng.uniform(-r, r)];
                    consider(place.clone(), off, &mut best);
                }
            }
        }
        Params {
            place: Some(best.1),
            off: best.2,
        }
    }

    // ---- execution ----

    /// The controller's action for a running skill. `settled`: the plan is done and the
    /// skill's target literal holds (a finished push then only backs off: its own box is
    /// stricter than the literal, and pushing on there once went round the plate and came down
    /// on what stood beside it).
    fn control(&self, s: &TabletopState, st: &Step, p: &Params, settled: bool) -> Vec<f64> {
        match &st.skill {
            Skill::PickPlace { obj, .. } => {
                let place = p.place.clone().unwrap_or(Place::Away);
                if self.cat(*obj) == "wine_bottle" {
                    self.bottle_expert(s, *obj, &place, p.off)
                } else if self.lifted_by_rim(*obj) {
                    self.rim_expert(s, *obj, &place, p.off)
                } else {
                    self.bowl_expert(s, *obj, &place, p.off)
                }
            }
            Skill::Push { obj, .. } => {
                let place = p.place.clone().unwrap_or(Place::Away);
                let (centre, rect) = match &place {
                    Place::Site(i) => match &self.spec.sites[*i].kind {
                        SiteKind::Zone(r) => (
                            [
                                (r[0] + r[2]) / 2.0 + p.off[0],
                                (r[1] + r[3]) / 2.0 + p.off[1],
                            ],
                            *r,
                        ),
                        _ => ([0.0; 2], [0.0; 4]),
                    },
                    Place::Table(x, y) => ([*x, *y], [x - 0.025, y - 0.025, x + 0.025, y + 0.025]),
                    Place::Edge => self.edge_target(s, *obj),
                    _ => ([0.0; 2], [0.0; 4]),
                };
                self.push_expert(s, *obj, centre, rect, place == Place::Edge, settled)
            }
            Skill::Drawer { k, open } => self.drawer_expert(s, *k, *open),
            Skill::Knob { on } => self.knob_expert(s, *on),
        }
    }

    /// Whether the skill has let go and backed off (what ends it once its postcondition holds).
    fn released(&self, s: &TabletopState, st: &Step) -> bool {
        if s.held().is_some() || s.finger_gap() < FINGER_OPEN - 0.003 {
            return false;
        }
        let anchor = match &st.skill {
            Skill::PickPlace { obj, .. } | Skill::Push { obj, .. } => {
                let o = s.object(*obj);
                if self.cat(*obj) == "wine_bottle" {
                    o.apply([0.0, 0.0, NECK_GRASP])
                } else {
                    add(o.p, [0.0, 0.0, 0.02])
                }
            }
            Skill::Drawer { k, .. } => self.handle_grip(s, *k, s.drawer_q()[*k]),
            Skill::Knob { .. } => s.stove_pose.apply(KNOB_LOCAL),
        };
        norm(sub(s.eef().p, anchor)) > 0.07
    }

    /// What a step ends on beyond its target literal: a step setting an object clear of a
    /// drawer's way ends once the object rests on the table clear of it; a push out over the
    /// table's edge once the object overhangs it.
    fn cleared(&self, s: &TabletopState, st: &Step) -> bool {
        match st.skill {
            Skill::Push {
                obj,
                place: Place::Edge,
            } => self.table_overhang(s, obj).is_some(),
            Skill::PickPlace {
                obj,
                place: Place::ClearOf(k),
            } => {
                s.held() != Some(Held::Object(obj))
                    && !self.in_drawer_way(s, obj, k)
                    && s.object(obj).p[2] < TABLE_TOP + 0.03
            }
            _ => true,
        }
    }

    /// The radius of object `obj`'s footprint on the table.
    pub(super) fn footprint_radius(&self, obj: usize) -> f64 {
        match self.cat(obj) {
            "plate" => PLATE_R,
            "akita_black_bowl" => 0.056,
            "wine_bottle" => BOTTLE[0],
            _ => 0.036,
        }
    }

    /// How far the point (x, y) lies outside drawer `k`'s footprint with the drawer pulled
    /// out to its stop (negative inside).
    fn drawer_way_distance(&self, s: &TabletopState, p: [f64; 2], k: usize) -> f64 {
        let (b, _) = self.drawer_box_at(s, k, DRAWER_RANGE[0]);
        let dx = (b[0] - p[0]).max(p[0] - b[2]);
        let dy = (b[1] - p[1]).max(p[1] - b[3]);
        if dx > 0.0 || dy > 0.0 {
            dx.max(0.0).hypot(dy.max(0.0))
        } else {
            dx.max(dy)
        }
    }

    /// Whether object `obj`, resting on the table, lies in drawer `k`'s way: within 1 cm of
    /// its footprint pulled out to the stop, and low enough that the drawer would push it or
    /// hang over it.
    pub fn in_drawer_way(&self, s: &TabletopState, obj: usize, k: usize) -> bool {
        let o = s.object(obj).p;
        let (_, under) = self.drawer_box_at(s, k, DRAWER_RANGE[0]);
        o[2] < under
            && self.drawer_way_distance(s, [o[0], o[1]], k) < self.footprint_radius(obj) + 0.01
    }

    /// A close-drawer step for a drawer above the one `st` puts an object into, if that
    /// drawer is more than 2 cm out (a drawer pulled out drags the one above by its handle).
    fn ajar_above(&self, s: &TabletopState, st: &Step) -> Option<Step> {
        let Skill::PickPlace {
            place: Place::Drawer(k),
            ..
        } = st.skill
        else {
            return None;
        };
        let q = s.drawer_q();
        let j = (k + 1..LEVELS.len()).find(|&j| q[j] < -0.02)?;
        let target = lit(true, "close", &[self.drawer_region(j)?]);
        let (skill, pre) = self.achiever(&target).ok()?;
        Some(Step {
            budget: skill.budget(),
            skill,
            target,
            pre,
        })
    }

    fn hold(&self, s: &TabletopState) -> Vec<f64> {
        let g = if s.grasp.is_some() { 1.0 } else { -1.0 };
        vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, g]
    }

    fn replan(&self, e: &mut TabletopExpert, s: &TabletopState, why: String) {
        e.false_for = 0;
        if e.retries.len() >= MAX_RETRIES {
            // No more re-plans: the current skill's controller (stateless, it recovers from
            // slips by itself) goes on.
            e.t = 0;
            return;
        }
        e.retries.push(Retry { step: e.step, why });
        match self.plan_from(s, false) {
            Ok((g, steps, _, _)) => {
                e.goal = g;
                e.steps = steps;
            }
            Err(err) => {
                e.steps.clear();
                e.error = Some(err);
            }
        }
        e.cur = 0;
        e.params = None;
        e.last = None;
        e.t = 0;
    }
}

impl Scripted for Tabletop {
    type Expert = TabletopExpert;
    fn expert(&self, s: &TabletopState, seed: u64) -> TabletopExpert {
        let (goal, steps, error) = match self.plan_from(s, false) {
            Ok((g, st, _, _)) => (g, st, None),
            Err(e) => (vec![], vec![], Some(e)),
        };
        TabletopExpert {
            goal,
            steps,
            cur: 0,
            params: None,
            t: 0,
            step: 0,
            retries: vec![],
            rng: Rng::new(seed),
            error,
            false_for: 0,
            last: None,
        }
    }
    fn expert_act(&self, e: &mut TabletopExpert, s: &TabletopState) -> Vec<f64> {
        e.step += 1;
        for _ in 0..4 {
            if e.error.is_some() {
                return self.hold(s);
            }
            if e.cur >= e.steps.len() {
                let f = self.frame(s);
                let m = self.judge.margins(&f, &e.goal);
                let idle = |e: &TabletopExpert| match &e.last {
                    Some((st, p)) => self.control(s, st, p, self.judge.holds(&f, &st.target)),
                    None => self.hold(s),
                };
                let Some(k) = m.iter().position(|&x| x <= 0.0) else {
                    e.false_for = 0;
                    return idle(e);
                };
                e.false_for += 1;
                if e.false_for < FALSE_STEPS || e.retries.len() >= MAX_RETRIES {
                    return idle(e);
                }
                let why = format!("{} is false once the plan is done", e.goal[k]);
                self.replan(e, s, why);
                if e.steps.is_empty() {
                    return self.hold(s);
                }
                continue;
            }
            let st = e.steps[e.cur].clone();
            if e.params.is_none() {
                // Into a drawer with one above it ajar (dragged out a few centimetres when the
                // one below was pulled: not open by the predicate's threshold, but over the
                // tray): close that one first.
                if let Some(close) = self.ajar_above(s, &st) {
                    e.steps.insert(e.cur, close);
                    continue;
                }
                let mut rng = e.rng.clone();
                e.params = Some(self.choose(s, &st, &mut rng));
                e.rng = rng;
                e.t = 0;
            }
            let holds = self.judge.holds(&self.frame(s), &st.target) && self.cleared(s, &st);
            if holds && self.released(s, &st) {
                e.cur += 1;
                e.last = e.params.take().map(|p| (st.clone(), p));
                e.false_for = 0;
                continue;
            }
            e.false_for = if holds { 0 } else { e.false_for + 1 };
            if e.t > st.budget && e.false_for >= FALSE_STEPS {
                let why = format!(
                    "{} did not achieve {} within {} steps",
                    st.skill.name(&self.spec),
                    st.target,
                    st.budget
                );
                self.replan(e, s, why);
                continue;
            }
            e.t += 1;
            let p = e.params.clone().unwrap_or(Params {
                place: None,
                off: [0.0; 2],
            });
            return self.control(s, &st, &p, false);
        }
        self.hold(s)
    }
    fn skill(&self, e: &TabletopExpert) -> Option<String> {
        let st = e.steps.get(e.cur)?;
        let mut name = st.skill.name(&self.spec);
        if let (Skill::PickPlace { .. } | Skill::Push { .. }, Some(p)) = (&st.skill, &e.params) {
            if let Some(Place::Table(x, y)) = &p.place {
                let at = format!("table ({x:.3}, {y:.3})");
                name = name.replace("a free table point", &at);
                if let Skill::PickPlace {
                    place: Place::ClearOf(k),
                    ..
                } = &st.skill
                {
                    name = name.replace(
                        &Place::ClearOf(*k).label(&self.spec),
                        &format!(
                            "{at}, clear of {}_{}_drawer",
                            self.spec.cabinet.0, LEVELS[*k].0
                        ),
                    );
                }
            }
        }
        Some(name)
    }
    fn retries(&self, e: &TabletopExpert) -> Vec<Retry> {
        e.retries.clone()
    }
    fn plan(&self, seed: u64) -> Result<Plan, PlanError> {
        let s = self.reset(seed);
        let t0 = std::time::Instant::now();
        let (_, steps, sat, branch) = self.plan_from(&s, false)?;
        // The first skill's parameters are sampled before executing: part of planning.
        if let Some(first) = steps.first() {
            let mut rng = Rng::new(crate::rng::derive(seed, 3));
            let _ = self.choose(&s, first, &mut rng);
        }
        Ok(self.to_plan(&steps, sat, branch, t0.elapsed().as_secs_f64()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tabletop(spec: &str) -> Tabletop {
        let path = format!("{}/../../{spec}", env!("CARGO_MANIFEST_DIR"));
        let text = std::fs::read_to_string(path).unwrap();
        let (domains, _) = evwm_stdlib::domain_set();
        let g = evwm_compiler::compile(&text, &domains).graph.unwrap();
        Tabletop::new(TabletopSpec::from_graph(&g).unwrap())
    }

    /// Drawer `k` pulled out to `q` (m), as the gripper dragging it would leave it.
    fn pull(s: &mut TabletopState, k: usize, q: f64) {
        let cab = s.cabinet_pose;
        let mut rel = cab.inverse().mul(&s.iso(s.drawers[k]));
        rel.p[1] = q;
        let at = cab.mul(&rel);
        s.physics.set_pose(s.drawers[k], at.p, wxyz(&at.q));
    }

    /// Into a drawer with one above it ajar (out more than 2 cm, not open by the predicate),
    /// the expert closes that one first; a drawer above that is shut, or one below, asks for
    /// nothing.
    #[test]
    fn a_drawer_ajar_above_is_closed_before_placing_below_it() {
        let t = tabletop("specs/goals/put_the_bowl_in_the_bottom_drawer.bddl");
        let into = |k: usize| Step {
            skill: Skill::PickPlace {
                obj: 0,
                place: Place::Drawer(k),
            },
            target: lit(true, "in", &["akita_black_bowl_1", "x"]),
            pre: vec![],
            budget: 150,
        };
        let s = t.reset(0);
        assert!(t.ajar_above(&s, &into(0)).is_none());
        let mut s = t.reset(0);
        pull(&mut s, 1, -0.06);
        assert!((s.drawer_q()[1] + 0.06).abs() < 1e-6, "{:?}", s.drawer_q());
        let close = t.ajar_above(&s, &into(0)).expect("a close step");
        assert_eq!(close.skill, Skill::Drawer { k: 1, open: false });
        assert_eq!(
            close.target.to_string(),
            "(close wooden_cabinet_1_middle_region)"
        );
        // The middle drawer ajar is below the top one: placing into the top asks nothing.
        assert!(t.ajar_above(&s, &into(2)).is_none());
        // Out 1 cm is shut enough.
        let mut s = t.reset(0);
        pull(&mut s, 1, -0.01);
        assert!(t.ajar_above(&s, &into(0)).is_none());
    }
}
