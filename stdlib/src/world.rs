//! The evaluator's view of the world: names resolved once into slots ([`Layout`]), and the state
//! of one time step as dense arrays indexed by those slots ([`WorldState`]).
//!
//! A [`Layout`] merges what the spec (the compiler's [`Graph`]) and the scene say about each
//! entity: its role (body, site, table surface, ...), category, parent, site half-sizes, joints
//! and articulation class. The scene wins where it speaks; otherwise the spec's table-zone
//! `:ranges` and the stdlib defaults of [`crate::table`] fill in. Graph entity `i` is
//! always slot `i`; scene-only entities follow.
//!
//! A planner builds a [`WorldState`] directly (`WorldState::new` and the setters), a log reader
//! converts each [`Frame`] with [`Layout::state`]. Both hold plain arrays (positions, matrices,
//! joint values, a contact bit matrix), so a structure-of-arrays batch evaluator can gather the
//! same fields per slot.

use crate::state::{Frame, Scene, SceneKind};
use crate::table::{self, JointClass};
use evwm_compiler::graph::{EntityKind, Graph};
use nalgebra::{Matrix3, Vector3};
use std::collections::{HashMap, HashSet};

/// Index of an entity in a [`Layout`].
pub type Slot = u32;
/// Index of a joint in a [`Layout`].
pub type JointSlot = u32;
/// Index of a symbolic predicate in a [`Layout`].
pub type PredSlot = u32;

/// What an entity is for the kernels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Role {
    /// An object or fixture: a body with a pose (its origin).
    Body,
    /// A site (region): a box with a pose and an orientation matrix.
    Site,
    /// A table surface (`main_table`, `floor`, ...): declared, never a body with a pose.
    Surface,
    /// A robot or agent.
    Agent,
    /// A bare symbol (BEHAVIOR room names).
    Symbol,
}

/// Which family of kernels a layout's atoms use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DomainKind {
    /// robosuite, navigation and deformable: geometric, joint and shape kernels.
    Geometric,
    /// omnigibson and other symbolic domains: every atom is read from `facts`.
    Symbolic,
}

#[derive(Clone, Debug)]
pub struct EntityInfo {
    pub name: String,
    pub role: Role,
    /// Declared as a fixture (in the scene, else the spec): static, attached to the world.
    pub fixture: bool,
    pub category: Option<String>,
    /// Sites: the entity the site is attached to (`None` for workspace zones).
    pub parent: Option<Slot>,
    /// Sites: the entity the site lies on, parent or not (a zone's table). `strict` requires
    /// contact with it for `On`.
    pub target: Option<Slot>,
    /// Sites (and objects whose scene entry gives them): box half-sizes in the entity's frame.
    pub half_extents: Option<Vector3<f64>>,
    /// The joints that decide Open/Close/TurnOn/TurnOff; `None` when nothing says.
    pub joints: Option<Vec<JointSlot>>,
    /// The articulation class whose thresholds apply (a site's is its parent's).
    pub joint_class: Option<&'static JointClass>,
}

/// Names resolved to slots, and what is known about each entity.
#[derive(Clone, Debug)]
pub struct Layout {
    pub domain: DomainKind,
    entities: Vec<EntityInfo>,
    by_name: HashMap<String, Slot>,
    joints: Vec<String>,
    joint_by_name: HashMap<String, JointSlot>,
    predicates: Vec<String>,
    pred_by_name: HashMap<String, PredSlot>,
    graph_entities: usize,
    /// The goal radius of `at` (navigation): the spec's `tau_g`, else its documented default.
    pub tau_g: f64,
    /// The Chamfer threshold of `shape_matches` (deformable): the spec's `tau_chamfer`, else
    /// its documented default.
    pub tau_chamfer: f64,
    /// Parts of each entity: the slots whose parent it is, in slot order (a deformable
    /// object's links, a target shape's points, a fixture's sites).
    parts: Vec<Vec<Slot>>,
}

fn is_surface_name(s: &str) -> bool {
    table::TABLE_SURFACES.contains(&s)
}

impl Layout {
    /// Build the layout of a spec (if any) and a scene (if any).
    pub fn new(graph: Option<&Graph>, scene: Option<&Scene>) -> Layout {
        let domain = match graph {
            Some(g) if !matches!(g.domain.as_str(), "robosuite" | "navigation" | "deformable") => {
                DomainKind::Symbolic
            }
            _ => DomainKind::Geometric,
        };
        let mut l = Layout {
            domain,
            entities: Vec::new(),
            by_name: HashMap::new(),
            joints: Vec::new(),
            joint_by_name: HashMap::new(),
            predicates: Vec::new(),
            pred_by_name: HashMap::new(),
            graph_entities: graph.map_or(0, |g| g.entities.len()),
            tau_g: graph
                .and_then(|g| g.verifier.get("tau_g").copied())
                .unwrap_or(table::GOAL_RADIUS),
            tau_chamfer: graph
                .and_then(|g| g.verifier.get("tau_chamfer").copied())
                .unwrap_or(table::CHAMFER_THRESHOLD),
            parts: Vec::new(),
        };
        let scene_entity = |name: &str| scene.and_then(|s| s.entities.get(name));

        // Pass 1: every name, with its role and category.
        let mut names: Vec<String> = Vec::new();
        if let Some(g) = graph {
            names.extend(g.entities.values().iter().map(|e| e.name.clone()));
        }
        if let Some(s) = scene {
            for n in s.entities.keys() {
                let in_graph = matches!(graph, Some(g) if g.entity_by_name(n).is_some());
                if !in_graph {
                    names.push(n.clone());
                }
            }
        }
        for (i, name) in names.iter().enumerate() {
            let ge = graph
                .and_then(|g| g.entities.values().get(i))
                .filter(|e| &e.name == name);
            let se = scene_entity(name);
            let category = se
                .and_then(|s| s.category.clone())
                .or_else(|| ge.and_then(|e| e.category.clone()));
            let surface = is_surface_name(name)
                || category.as_deref().is_some_and(is_surface_name)
                || ge.is_some_and(|e| e.has_type("table"));
            let role = match (se.map(|s| s.kind), ge.map(|e| e.kind)) {
                (Some(SceneKind::Site), _) => Role::Site,
                (Some(SceneKind::Agent), _) => Role::Agent,
                (Some(_), _) | (None, Some(EntityKind::Object | EntityKind::Fixture)) => {
                    if surface {
                        Role::Surface
                    } else {
                        Role::Body
                    }
                }
                (None, Some(EntityKind::Region)) => Role::Site,
                (None, Some(EntityKind::Symbol)) => Role::Symbol,
                (None, None) => Role::Body,
            };
            let fixture = match (se.map(|s| s.kind), ge.map(|e| e.kind)) {
                (Some(k), _) => k == SceneKind::Fixture,
                (None, Some(k)) => k == EntityKind::Fixture,
                (None, None) => false,
            };
            let slot = l.push_entity(name.clone(), role, category);
            l.entities[slot as usize].fixture = fixture;
        }

        // Pass 2: parents, targets, sizes, joints and classes (these refer to other slots).
        for (i, name) in names.iter().enumerate() {
            let name = name.clone();
            let ge = graph
                .and_then(|g| g.entities.values().get(i))
                .filter(|e| e.name == name);
            let se = scene_entity(&name);
            let role = l.entities[i].role;
            let region = ge.and_then(|e| e.region.as_ref());

            let parent: Option<Slot> = match se.and_then(|s| s.parent.as_ref()) {
                Some(Some(p)) => Some(l.intern_entity(p)),
                Some(None) => None,
                None => ge
                    .and_then(|e| e.parent)
                    .and_then(|p| graph.map(|g| g.entities[p].name.clone()))
                    .map(|p| l.intern_entity(&p)),
            };
            // The entity a site lies on: the spec's `:target`, else its parent, else a table
            // surface whose name prefixes the site's (`main_table_plate_region`).
            let target = match region {
                Some(r) => l.by_name.get(&r.target).copied().or(parent),
                None => parent,
            }
            .or_else(|| {
                if role != Role::Site {
                    return None;
                }
                let surfaces = l
                    .entities
                    .iter()
                    .enumerate()
                    .filter(|(_, e)| e.role == Role::Surface);
                surfaces
                    .filter(|(_, e)| name.starts_with(&format!("{}_", e.name)))
                    .max_by_key(|(_, e)| e.name.len())
                    .map(|(j, _)| j as Slot)
            });
            let parent_category = parent.and_then(|p| l.entities[p as usize].category.clone());
            let local: Option<String> = region.map(|r| r.local_name.clone()).or_else(|| {
                let p = parent?;
                name.strip_prefix(&format!("{}_", l.entities[p as usize].name))
                    .map(str::to_string)
            });
            let site_default = match (&parent_category, &local) {
                (Some(c), Some(r)) => table::site_default(c, r),
                _ => None,
            };

            let half_extents = se
                .and_then(|s| s.half_extents)
                .map(Vector3::from)
                .or_else(|| {
                    if role != Role::Site {
                        return None;
                    }
                    if let Some(rg) = region.and_then(|r| r.ranges.first()) {
                        let [xmin, ymin, xmax, ymax] = *rg;
                        return Some(Vector3::new(
                            (xmax - xmin) / 2.0,
                            (ymax - ymin) / 2.0,
                            table::ZONE_HALF_HEIGHT,
                        ));
                    }
                    site_default.map(|d| Vector3::from(d.half_extents))
                });

            let own_class = || {
                let cat = l.entities[i].category.as_deref()?;
                table::joint_class(cat)
                    .or_else(|| ge.and_then(|e| e.types.iter().find_map(|t| table::joint_class(t))))
            };
            let joint_class = match role {
                Role::Site => parent_category
                    .as_deref()
                    .and_then(table::joint_class)
                    .or_else(|| {
                        let p = parent?;
                        graph?
                            .entity_by_name(&l.entities[p as usize].name)
                            .and_then(|pe| graph.map(|g| &g.entities[pe]))
                            .and_then(|pe| pe.types.iter().find_map(|t| table::joint_class(t)))
                    }),
                Role::Body => own_class(),
                _ => None,
            };

            let joint_names: Option<Vec<String>> =
                se.and_then(|s| s.joints.clone()).or_else(|| match role {
                    Role::Site => {
                        let d = site_default?;
                        let p = &l.entities[parent? as usize].name;
                        Some(d.joints.iter().map(|s| format!("{p}_{s}")).collect())
                    }
                    Role::Body => {
                        let c = joint_class?;
                        if c.default_joints.is_empty() {
                            return None;
                        }
                        Some(
                            c.default_joints
                                .iter()
                                .map(|s| format!("{name}_{s}"))
                                .collect(),
                        )
                    }
                    _ => None,
                });
            let joints = joint_names.map(|v| v.iter().map(|j| l.intern_joint(j)).collect());

            let e = &mut l.entities[i];
            e.parent = parent;
            e.target = target;
            e.half_extents = half_extents;
            e.joints = joints;
            e.joint_class = joint_class;
        }

        if let Some(g) = graph {
            for a in g.atoms.values() {
                l.intern_predicate(&a.predicate);
            }
        }
        l.parts = vec![Vec::new(); l.entities.len()];
        for (i, e) in l.entities.iter().enumerate() {
            if let Some(p) = e.parent {
                l.parts[p as usize].push(i as Slot);
            }
        }
        l
    }

    fn push_entity(&mut self, name: String, role: Role, category: Option<String>) -> Slot {
        let slot = self.entities.len() as Slot;
        self.by_name.insert(name.clone(), slot);
        self.entities.push(EntityInfo {
            name,
            role,
            fixture: false,
            category,
            parent: None,
            target: None,
            half_extents: None,
            joints: None,
            joint_class: None,
        });
        slot
    }

    fn intern_entity(&mut self, name: &str) -> Slot {
        match self.by_name.get(name) {
            Some(&s) => s,
            None => {
                let role = if is_surface_name(name) {
                    Role::Surface
                } else {
                    Role::Body
                };
                self.push_entity(name.to_string(), role, None)
            }
        }
    }

    fn intern_joint(&mut self, name: &str) -> JointSlot {
        if let Some(&j) = self.joint_by_name.get(name) {
            return j;
        }
        let j = self.joints.len() as JointSlot;
        self.joints.push(name.to_string());
        self.joint_by_name.insert(name.to_string(), j);
        j
    }

    /// Register a symbolic predicate so that facts naming it are kept.
    pub fn intern_predicate(&mut self, name: &str) -> PredSlot {
        if let Some(&p) = self.pred_by_name.get(name) {
            return p;
        }
        let p = self.predicates.len() as PredSlot;
        self.predicates.push(name.to_string());
        self.pred_by_name.insert(name.to_string(), p);
        p
    }

    pub fn entities(&self) -> &[EntityInfo] {
        &self.entities
    }
    pub fn entity(&self, s: Slot) -> &EntityInfo {
        &self.entities[s as usize]
    }
    pub fn len(&self) -> usize {
        self.entities.len()
    }
    pub fn is_empty(&self) -> bool {
        self.entities.is_empty()
    }
    /// The entities whose parent is `s` (the parts of a deformable object or a target shape),
    /// in slot order; empty for a slot outside the layout.
    pub fn parts(&self, s: Slot) -> &[Slot] {
        self.parts.get(s as usize).map_or(&[], |v| v.as_slice())
    }
    pub fn slot(&self, name: &str) -> Option<Slot> {
        self.by_name.get(name).copied()
    }
    /// The slot of the graph's entity `id` (graph entity `i` is slot `i`).
    pub fn graph_slot(&self, id: evwm_compiler::graph::EntityId) -> Slot {
        debug_assert!(id.index() < self.graph_entities);
        id.index() as Slot
    }
    pub fn joint_names(&self) -> &[String] {
        &self.joints
    }
    pub fn joint_slot(&self, name: &str) -> Option<JointSlot> {
        self.joint_by_name.get(name).copied()
    }
    pub fn predicate_slot(&self, name: &str) -> Option<PredSlot> {
        self.pred_by_name.get(name).copied()
    }
    pub fn predicates(&self) -> &[String] {
        &self.predicates
    }

    /// Convert one frame. Names the layout does not know are ignored (no atom can refer to
    /// them); a contact pair or fact naming one is dropped.
    pub fn state(&self, frame: &Frame) -> WorldState {
        let mut st = WorldState::new(self);
        st.t = frame.t;
        for (name, pose) in &frame.poses {
            if let Some(s) = self.slot(name) {
                st.set_pose(s, pose.position(), pose.rotation());
            }
        }
        for (name, &q) in &frame.joints {
            if let Some(j) = self.joint_slot(name) {
                st.joints[j as usize] = Some(q);
            }
        }
        if let Some(pairs) = &frame.contacts {
            let mut c = ContactSet::new(self.len());
            for [a, b] in pairs {
                if let (Some(a), Some(b)) = (self.slot(a), self.slot(b)) {
                    c.insert(a, b);
                }
            }
            st.contacts = Some(c);
        }
        if let Some(facts) = &frame.facts {
            let mut set = FactSet::default();
            for f in facts {
                let Some((p, args)) = f.split_first() else {
                    continue;
                };
                let Some(p) = self.predicate_slot(p) else {
                    continue;
                };
                let args: Option<Vec<Slot>> = args
                    .iter()
                    .map(|a| self.slot(a.trim_start_matches('?')))
                    .collect();
                if let Some(args) = args {
                    set.insert(p, &args);
                }
            }
            st.facts = Some(set);
        }
        st
    }
}

/// Unordered pairs of entities in contact, as a bit matrix.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ContactSet {
    n: usize,
    bits: Vec<u64>,
}

impl ContactSet {
    pub fn new(n: usize) -> Self {
        ContactSet {
            n,
            bits: vec![0; (n * n).div_ceil(64)],
        }
    }
    fn bit(&self, a: Slot, b: Slot) -> Option<usize> {
        let (a, b) = (a as usize, b as usize);
        (a < self.n && b < self.n).then_some(a * self.n + b)
    }
    /// Record that `a` and `b` touch (both orders). Out-of-range slots are ignored.
    pub fn insert(&mut self, a: Slot, b: Slot) {
        for (x, y) in [(a, b), (b, a)] {
            if let Some(i) = self.bit(x, y) {
                self.bits[i / 64] |= 1 << (i % 64);
            }
        }
    }
    pub fn contains(&self, a: Slot, b: Slot) -> bool {
        self.bit(a, b)
            .is_some_and(|i| self.bits[i / 64] >> (i % 64) & 1 == 1)
    }
}

/// Symbolic ground atoms that hold: predicate slot and argument slots.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FactSet {
    set: HashSet<Vec<u32>>,
}

impl FactSet {
    pub fn insert(&mut self, pred: PredSlot, args: &[Slot]) {
        let mut k = Vec::with_capacity(args.len() + 1);
        k.push(pred);
        k.extend_from_slice(args);
        self.set.insert(k);
    }
    pub fn contains(&self, pred: PredSlot, args: &[Slot]) -> bool {
        let mut k = Vec::with_capacity(args.len() + 1);
        k.push(pred);
        k.extend_from_slice(args);
        self.set.contains(&k)
    }
    pub fn len(&self) -> usize {
        self.set.len()
    }
    pub fn is_empty(&self) -> bool {
        self.set.is_empty()
    }
}

/// One time step, by slot. `None` everywhere means "not recorded" (an atom needing it is
/// unknown), never "zero".
#[derive(Clone, Debug)]
pub struct WorldState {
    pub t: f64,
    /// World positions (body origins, site centres).
    pub pos: Vec<Option<Vector3<f64>>>,
    /// Orientation matrices, frame to world.
    pub rot: Vec<Option<Matrix3<f64>>>,
    /// Joint positions by joint slot.
    pub joints: Vec<Option<f64>>,
    /// `None`: contacts not recorded.
    pub contacts: Option<ContactSet>,
    /// `None`: symbolic atoms unknown; `Some`: closed world.
    pub facts: Option<FactSet>,
}

impl WorldState {
    /// A state of `layout` where nothing is known.
    pub fn new(layout: &Layout) -> Self {
        WorldState {
            t: 0.0,
            pos: vec![None; layout.len()],
            rot: vec![None; layout.len()],
            joints: vec![None; layout.joint_names().len()],
            contacts: None,
            facts: None,
        }
    }
    #[inline]
    pub fn set_pose(&mut self, s: Slot, pos: Vector3<f64>, rot: Option<Matrix3<f64>>) {
        if let Some(p) = self.pos.get_mut(s as usize) {
            *p = Some(pos);
            self.rot[s as usize] = rot;
        }
    }
    pub fn set_joint(&mut self, j: JointSlot, q: f64) {
        if let Some(x) = self.joints.get_mut(j as usize) {
            *x = Some(q);
        }
    }
    /// Record a contact; the first call makes contacts known (empty) for this state.
    pub fn set_contact(&mut self, a: Slot, b: Slot) {
        let n = self.pos.len();
        self.contacts
            .get_or_insert_with(|| ContactSet::new(n))
            .insert(a, b);
    }
    pub fn position(&self, s: Slot) -> Option<Vector3<f64>> {
        self.pos.get(s as usize).copied().flatten()
    }
    pub fn rotation(&self, s: Slot) -> Option<Matrix3<f64>> {
        self.rot.get(s as usize).copied().flatten()
    }
    pub fn joint(&self, j: JointSlot) -> Option<f64> {
        self.joints.get(j as usize).copied().flatten()
    }
    /// `None` when contacts were not recorded.
    pub fn in_contact(&self, a: Slot, b: Slot) -> Option<bool> {
        self.contacts.as_ref().map(|c| c.contains(a, b))
    }
}
