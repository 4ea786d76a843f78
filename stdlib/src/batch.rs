//! A batch of world states laid out as structure-of-arrays, and the kernels over it.
//!
//! A planner scores many candidate states of one layout at once. [`StateBatch`] holds them as
//! columns: for every slot one column per position axis, nine per orientation entry and one
//! "known" column each; one column per joint; one boolean column per contact pair that any lane
//! records. Lane `i` of the batch is one [`WorldState`] (`StateBatch::lane` gives it back), and
//! [`crate::registry::eval_atom_batch`] gives, for every lane, exactly what [`crate::registry::eval_atom`] gives
//! on that lane's state: the dispatch on roles, profile and contact requirements is done once per
//! atom, and the per-lane arithmetic is the scalar kernels' own functions
//! ([`crate::kernels::geom`], [`crate::kernels::joints`], [`crate::kernels::events`]).

use crate::kernels::events::{self, EventPred, Thresholds};
use crate::kernels::geom;
use crate::kernels::joints;
use crate::kernels::shape;
use crate::kernels::{Eval, Primitive, Profile, Truth};
use crate::world::{FactSet, JointSlot, Layout, Role, Slot, WorldState};
use nalgebra::{Matrix3, Vector3};
use std::collections::HashMap;

type V3 = Vector3<f64>;
type M3 = Matrix3<f64>;

/// `n` states of one layout, by column.
#[derive(Clone, Debug)]
pub struct StateBatch {
    n: usize,
    slots: usize,
    njoints: usize,
    /// Time of each lane.
    pub t: Vec<f64>,
    /// `(slot * 3 + axis) * n + lane`.
    pos: Vec<f64>,
    /// `slot * n + lane`.
    pos_known: Vec<bool>,
    /// `(slot * 9 + k) * n + lane`, row-major entries.
    rot: Vec<f64>,
    rot_known: Vec<bool>,
    /// `joint * n + lane`.
    joint: Vec<f64>,
    joint_known: Vec<bool>,
    /// Per lane: contacts recorded.
    contacts_known: Vec<bool>,
    /// Column of each unordered pair `(min, max)` that some lane records.
    contact_index: HashMap<(Slot, Slot), usize>,
    contact_cols: Vec<Vec<bool>>,
    /// Per lane: symbolic facts.
    facts: Vec<Option<FactSet>>,
}

fn pair(a: Slot, b: Slot) -> (Slot, Slot) {
    (a.min(b), a.max(b))
}

impl StateBatch {
    /// `n` states of `layout` where nothing is known.
    pub fn new(layout: &Layout, n: usize) -> Self {
        let slots = layout.len();
        let njoints = layout.joint_names().len();
        StateBatch {
            n,
            slots,
            njoints,
            t: vec![0.0; n],
            pos: vec![0.0; slots * 3 * n],
            pos_known: vec![false; slots * n],
            rot: vec![0.0; slots * 9 * n],
            rot_known: vec![false; slots * n],
            joint: vec![0.0; njoints * n],
            joint_known: vec![false; njoints * n],
            contacts_known: vec![false; n],
            contact_index: HashMap::new(),
            contact_cols: Vec::new(),
            facts: vec![None; n],
        }
    }

    /// A batch holding `states` (each of `layout`) as its lanes.
    pub fn from_states(layout: &Layout, states: &[WorldState]) -> Self {
        let mut b = StateBatch::new(layout, states.len());
        for (i, st) in states.iter().enumerate() {
            b.set_state(i, st);
        }
        b
    }

    pub fn len(&self) -> usize {
        self.n
    }
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }
    pub fn slots(&self) -> usize {
        self.slots
    }

    /// Overwrite lane `i` with `st`. Slots and joints beyond the layout's are ignored.
    pub fn set_state(&mut self, i: usize, st: &WorldState) {
        if i >= self.n {
            return;
        }
        self.t[i] = st.t;
        for s in 0..self.slots {
            let s = s as Slot;
            match st.position(s) {
                Some(p) => self.set_position(i, s, p),
                None => self.pos_known[s as usize * self.n + i] = false,
            }
            match st.rotation(s) {
                Some(r) => self.set_rotation(i, s, Some(r)),
                None => self.set_rotation(i, s, None),
            }
        }
        for j in 0..self.njoints {
            match st.joint(j as JointSlot) {
                Some(q) => self.set_joint(i, j as JointSlot, Some(q)),
                None => self.set_joint(i, j as JointSlot, None),
            }
        }
        for col in &mut self.contact_cols {
            col[i] = false;
        }
        self.contacts_known[i] = st.contacts.is_some();
        if st.contacts.is_some() {
            for a in 0..self.slots as Slot {
                for b in a..self.slots as Slot {
                    if st.in_contact(a, b) == Some(true) {
                        self.set_contact(i, a, b);
                    }
                }
            }
        }
        self.facts[i] = st.facts.clone();
    }

    /// Lane `i` as a [`WorldState`] of `layout`.
    pub fn lane(&self, layout: &Layout, i: usize) -> WorldState {
        let mut st = WorldState::new(layout);
        if i >= self.n {
            return st;
        }
        st.t = self.t[i];
        for s in 0..self.slots.min(st.pos.len()) {
            st.pos[s] = self.position(i, s as Slot);
            st.rot[s] = self.rotation(i, s as Slot);
        }
        for j in 0..self.njoints as JointSlot {
            if let Some(q) = self.joint(i, j) {
                st.set_joint(j, q);
            }
        }
        if self.contacts_known[i] {
            st.contacts = Some(crate::world::ContactSet::new(st.pos.len()));
            for (&(a, b), &c) in &self.contact_index {
                if self.contact_cols[c][i] {
                    st.set_contact(a, b);
                }
            }
        }
        st.facts = self.facts[i].clone();
        st
    }

    /// Set the position of `slot` in lane `i` (its orientation is left as it was).
    #[inline]
    pub fn set_position(&mut self, i: usize, slot: Slot, p: V3) {
        let s = slot as usize;
        if i >= self.n || s >= self.slots {
            return;
        }
        for k in 0..3 {
            self.pos[(s * 3 + k) * self.n + i] = p[k];
        }
        self.pos_known[s * self.n + i] = true;
    }

    /// Forget the position of `slot` in lane `i`.
    #[inline]
    pub fn clear_position(&mut self, i: usize, slot: Slot) {
        if i < self.n && (slot as usize) < self.slots {
            self.pos_known[slot as usize * self.n + i] = false;
        }
    }

    /// Set (or, with `None`, forget) the orientation of `slot` in lane `i`.
    #[inline]
    pub fn set_rotation(&mut self, i: usize, slot: Slot, r: Option<M3>) {
        let s = slot as usize;
        if i >= self.n || s >= self.slots {
            return;
        }
        match r {
            Some(r) => {
                for row in 0..3 {
                    for col in 0..3 {
                        self.rot[(s * 9 + row * 3 + col) * self.n + i] = r[(row, col)];
                    }
                }
                self.rot_known[s * self.n + i] = true;
            }
            None => self.rot_known[s * self.n + i] = false,
        }
    }

    #[inline]
    pub fn set_joint(&mut self, i: usize, j: JointSlot, q: Option<f64>) {
        let j = j as usize;
        if i >= self.n || j >= self.njoints {
            return;
        }
        self.joint[j * self.n + i] = q.unwrap_or(0.0);
        self.joint_known[j * self.n + i] = q.is_some();
    }

    /// Record a contact in lane `i`; contacts of the lane become known.
    #[inline]
    pub fn set_contact(&mut self, i: usize, a: Slot, b: Slot) {
        if i >= self.n || a as usize >= self.slots || b as usize >= self.slots {
            return;
        }
        self.contacts_known[i] = true;
        let n = self.n;
        let cols = &mut self.contact_cols;
        let c = *self.contact_index.entry(pair(a, b)).or_insert_with(|| {
            cols.push(vec![false; n]);
            cols.len() - 1
        });
        self.contact_cols[c][i] = true;
    }

    /// Remove one contact of lane `i` (a no-op where it was not recorded). Whether the lane's
    /// contacts are known is left as it was: a known lane stays known, without this pair.
    #[inline]
    pub fn clear_contact(&mut self, i: usize, a: Slot, b: Slot) {
        if i >= self.n {
            return;
        }
        if let Some(&c) = self.contact_index.get(&pair(a, b)) {
            self.contact_cols[c][i] = false;
        }
    }

    /// Write contact `(a, b)` on every lane at once: lane `i` in contact when `value(i)` (called
    /// once per lane, in order). A lane set in contact has its contacts known (as
    /// [`StateBatch::set_contact`]); a lane cleared keeps what it had (as
    /// [`StateBatch::clear_contact`]). One column lookup for all lanes.
    pub fn set_contact_lanes(&mut self, a: Slot, b: Slot, mut value: impl FnMut(usize) -> bool) {
        if a as usize >= self.slots || b as usize >= self.slots {
            return;
        }
        let n = self.n;
        let mut col = self.contact_index.get(&pair(a, b)).copied();
        for i in 0..n {
            let v = value(i);
            let c = match col {
                Some(c) => c,
                // No lane records the pair yet: its column starts at the first lane in contact.
                None if !v => continue,
                None => {
                    self.contact_cols.push(vec![false; n]);
                    let c = self.contact_cols.len() - 1;
                    self.contact_index.insert(pair(a, b), c);
                    col = Some(c);
                    c
                }
            };
            self.contact_cols[c][i] = v;
            self.contacts_known[i] |= v;
        }
    }

    /// Mark contacts of lane `i` as recorded (`true`, none unless set) or not recorded.
    pub fn set_contacts_known(&mut self, i: usize, known: bool) {
        if i < self.n {
            self.contacts_known[i] = known;
        }
    }

    pub fn set_facts(&mut self, i: usize, facts: Option<FactSet>) {
        if i < self.n {
            self.facts[i] = facts;
        }
    }

    pub fn position(&self, i: usize, slot: Slot) -> Option<V3> {
        let s = slot as usize;
        if i >= self.n || s >= self.slots || !self.pos_known[s * self.n + i] {
            return None;
        }
        let n = self.n;
        Some(V3::new(
            self.pos[(s * 3) * n + i],
            self.pos[(s * 3 + 1) * n + i],
            self.pos[(s * 3 + 2) * n + i],
        ))
    }

    pub fn rotation(&self, i: usize, slot: Slot) -> Option<M3> {
        let s = slot as usize;
        if i >= self.n || s >= self.slots || !self.rot_known[s * self.n + i] {
            return None;
        }
        let n = self.n;
        let e = |k: usize| self.rot[(s * 9 + k) * n + i];
        Some(M3::new(
            e(0),
            e(1),
            e(2),
            e(3),
            e(4),
            e(5),
            e(6),
            e(7),
            e(8),
        ))
    }

    pub fn joint(&self, i: usize, j: JointSlot) -> Option<f64> {
        let j = j as usize;
        if i >= self.n || j >= self.njoints || !self.joint_known[j * self.n + i] {
            return None;
        }
        Some(self.joint[j * self.n + i])
    }

    /// `None` when lane `i` records no contacts.
    pub fn in_contact(&self, i: usize, a: Slot, b: Slot) -> Option<bool> {
        if i >= self.n || !self.contacts_known[i] {
            return None;
        }
        if a as usize >= self.slots || b as usize >= self.slots {
            return Some(false);
        }
        Some(
            self.contact_index
                .get(&pair(a, b))
                .is_some_and(|&c| self.contact_cols[c][i]),
        )
    }

    /// The column of one contact pair, resolved once per atom.
    fn contact_view(&self, a: Slot, b: Slot) -> ContactView<'_> {
        ContactView {
            known: &self.contacts_known,
            col: self
                .contact_index
                .get(&pair(a, b))
                .map(|&c| self.contact_cols[c].as_slice()),
        }
    }

    pub fn facts(&self, i: usize) -> Option<&FactSet> {
        self.facts.get(i).and_then(|f| f.as_ref())
    }
}

/// The position columns of one slot, resolved once per atom.
struct PosCols<'a> {
    x: &'a [f64],
    y: &'a [f64],
    z: &'a [f64],
    known: &'a [bool],
}

impl PosCols<'_> {
    #[inline]
    fn get(&self, i: usize) -> Option<V3> {
        if self.known[i] {
            Some(V3::new(self.x[i], self.y[i], self.z[i]))
        } else {
            None
        }
    }
}

/// The orientation columns of one slot.
struct RotCols<'a> {
    e: [&'a [f64]; 9],
    known: &'a [bool],
}

impl RotCols<'_> {
    #[inline]
    fn get(&self, i: usize) -> Option<M3> {
        if self.known[i] {
            let e = &self.e;
            Some(M3::new(
                e[0][i], e[1][i], e[2][i], e[3][i], e[4][i], e[5][i], e[6][i], e[7][i], e[8][i],
            ))
        } else {
            None
        }
    }
}

impl StateBatch {
    /// Columns of a slot below `self.slots`.
    fn pos_cols(&self, slot: Slot) -> PosCols<'_> {
        let (s, n) = (slot as usize, self.n);
        let col = |k: usize| &self.pos[(s * 3 + k) * n..(s * 3 + k + 1) * n];
        PosCols {
            x: col(0),
            y: col(1),
            z: col(2),
            known: &self.pos_known[s * n..(s + 1) * n],
        }
    }
    fn rot_cols(&self, slot: Slot) -> RotCols<'_> {
        let (s, n) = (slot as usize, self.n);
        let col = |k: usize| &self.rot[(s * 9 + k) * n..(s * 9 + k + 1) * n];
        RotCols {
            e: std::array::from_fn(col),
            known: &self.rot_known[s * n..(s + 1) * n],
        }
    }
}

struct ContactView<'a> {
    known: &'a [bool],
    col: Option<&'a [bool]>,
}

impl ContactView<'_> {
    #[inline]
    fn get(&self, i: usize) -> Option<bool> {
        if !self.known[i] {
            return None;
        }
        Some(self.col.is_some_and(|c| c[i]))
    }
}

fn fill(out_t: &mut [Truth], out_m: &mut [f64], e: Eval) {
    out_t.fill(e.truth);
    out_m.fill(e.margin);
}

#[inline]
fn put(out_t: &mut [Truth], out_m: &mut [f64], i: usize, e: Eval) {
    out_t[i] = e.truth;
    out_m[i] = e.margin;
}

// The batch kernels the registry's rows name (`crate::registry::PRIMITIVES`), one per
// primitive, each lane's verdict the scalar kernel's. They share one signature, so the arity
// is matched here: a wrong one gives unknown, as on one state.

pub(crate) fn on_kernel(
    layout: &Layout,
    batch: &StateBatch,
    profile: Profile,
    _: Primitive,
    args: &[Slot],
    out_t: &mut [Truth],
    out_m: &mut [f64],
) {
    match *args {
        [a, b] => on_batch(layout, batch, profile, a, b, out_t, out_m),
        _ => fill(out_t, out_m, Eval::UNKNOWN),
    }
}

pub(crate) fn in_kernel(
    layout: &Layout,
    batch: &StateBatch,
    profile: Profile,
    _: Primitive,
    args: &[Slot],
    out_t: &mut [Truth],
    out_m: &mut [f64],
) {
    match *args {
        [a, b] => in_batch(layout, batch, profile, a, b, out_t, out_m),
        _ => fill(out_t, out_m, Eval::UNKNOWN),
    }
}

pub(crate) fn up_kernel(
    layout: &Layout,
    batch: &StateBatch,
    _: Profile,
    _: Primitive,
    args: &[Slot],
    out_t: &mut [Truth],
    out_m: &mut [f64],
) {
    let &[a] = args else {
        return fill(out_t, out_m, Eval::UNKNOWN);
    };
    if layout.entity(a).role != Role::Body {
        return fill(out_t, out_m, Eval::UNKNOWN);
    }
    let pa = batch.pos_cols(a);
    for i in 0..batch.len() {
        let e = match pa.get(i) {
            Some(p) => geom::up(&p),
            None => Eval::UNKNOWN,
        };
        put(out_t, out_m, i, e);
    }
}

pub(crate) fn at_kernel(
    layout: &Layout,
    batch: &StateBatch,
    _: Profile,
    _: Primitive,
    args: &[Slot],
    out_t: &mut [Truth],
    out_m: &mut [f64],
) {
    let &[a, g] = args else {
        return fill(out_t, out_m, Eval::UNKNOWN);
    };
    let (pa, pg) = (batch.pos_cols(a), batch.pos_cols(g));
    for i in 0..batch.len() {
        let e = match (pa.get(i), pg.get(i)) {
            (Some(x), Some(y)) => geom::at(&x, &y, layout.tau_g),
            _ => Eval::UNKNOWN,
        };
        put(out_t, out_m, i, e);
    }
}

pub(crate) fn shape_kernel(
    layout: &Layout,
    batch: &StateBatch,
    _: Profile,
    _: Primitive,
    args: &[Slot],
    out_t: &mut [Truth],
    out_m: &mut [f64],
) {
    let &[r, g] = args else {
        return fill(out_t, out_m, Eval::UNKNOWN);
    };
    let parts = || layout.parts(r).iter().chain(layout.parts(g));
    if parts().any(|&s| s as usize >= batch.slots()) {
        // A part the batch has no column for is never known (as on one state).
        return fill(out_t, out_m, Eval::UNKNOWN);
    }
    let cols = |s: Slot| batch.pos_cols(s);
    let (pr, pg): (Vec<PosCols>, Vec<PosCols>) = (
        layout.parts(r).iter().map(|&s| cols(s)).collect(),
        layout.parts(g).iter().map(|&s| cols(s)).collect(),
    );
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for i in 0..batch.len() {
        let e = if gather_lane(&pr, i, &mut a) && gather_lane(&pg, i, &mut b) {
            shape::shape_matches(&a, &b, layout.tau_chamfer)
        } else {
            Eval::UNKNOWN
        };
        put(out_t, out_m, i, e);
    }
}

pub(crate) fn contact_kernel(
    _: &Layout,
    batch: &StateBatch,
    _: Profile,
    _: Primitive,
    args: &[Slot],
    out_t: &mut [Truth],
    out_m: &mut [f64],
) {
    let &[a, b] = args else {
        return fill(out_t, out_m, Eval::UNKNOWN);
    };
    let c = batch.contact_view(a, b);
    for i in 0..batch.len() {
        put(out_t, out_m, i, geom::contact_term(c.get(i)));
    }
}

pub(crate) fn symbolic_kernel(
    _: &Layout,
    batch: &StateBatch,
    _: Profile,
    prim: Primitive,
    args: &[Slot],
    out_t: &mut [Truth],
    out_m: &mut [f64],
) {
    let Primitive::Symbolic(p) = prim else {
        return fill(out_t, out_m, Eval::UNKNOWN);
    };
    for i in 0..batch.len() {
        let e = match batch.facts(i) {
            None => Eval::UNKNOWN,
            Some(f) => {
                let b = f.contains(p, args);
                Eval::known(b, if b { 1.0 } else { -1.0 })
            }
        };
        put(out_t, out_m, i, e);
    }
}

/// Event predicates are not defined on one state: unknown here (see [`eval_event_batch`]).
pub(crate) fn unknown_kernel(
    _: &Layout,
    _: &StateBatch,
    _: Profile,
    _: Primitive,
    _: &[Slot],
    out_t: &mut [Truth],
    out_m: &mut [f64],
) {
    fill(out_t, out_m, Eval::UNKNOWN)
}

/// The positions of one lane from resolved part columns, as [`shape::gather`] collects them.
fn gather_lane(cols: &[PosCols], i: usize, out: &mut Vec<V3>) -> bool {
    out.clear();
    for c in cols {
        match c.get(i) {
            Some(p) => out.push(p),
            None => return false,
        }
    }
    true
}

fn on_batch(
    layout: &Layout,
    batch: &StateBatch,
    profile: Profile,
    a: Slot,
    b: Slot,
    out_t: &mut [Truth],
    out_m: &mut [f64],
) {
    if layout.entity(a).role != Role::Body {
        return fill(out_t, out_m, Eval::UNKNOWN);
    }
    let eb = layout.entity(b);
    match eb.role {
        Role::Body => {
            let c = batch.contact_view(a, b);
            let (pa, pb) = (batch.pos_cols(a), batch.pos_cols(b));
            for i in 0..batch.len() {
                let e = match (pa.get(i), pb.get(i)) {
                    (Some(pa), Some(pb)) => geom::on_body(&pa, &pb, c.get(i)),
                    _ => Eval::UNKNOWN,
                };
                put(out_t, out_m, i, e);
            }
        }
        Role::Site => {
            let Some(h) = eb.half_extents else {
                return fill(out_t, out_m, Eval::UNKNOWN);
            };
            let rule = geom::site_contact(layout, profile, a, b);
            let pair = match rule {
                geom::SiteContact::With(c) => Some(batch.contact_view(a, c)),
                _ => None,
            };
            let (pa, pb, rb) = (batch.pos_cols(a), batch.pos_cols(b), batch.rot_cols(b));
            for i in 0..batch.len() {
                let e = match (pa.get(i), pb.get(i), rb.get(i)) {
                    (Some(pa), Some(ps), Some(rs)) => {
                        let c = match (&pair, rule) {
                            (Some(v), _) => v.get(i),
                            (None, geom::SiteContact::NotNeeded) => Some(true),
                            (None, _) => None,
                        };
                        geom::on_site(&pa, &ps, &rs, &h, c)
                    }
                    _ => Eval::UNKNOWN,
                };
                put(out_t, out_m, i, e);
            }
        }
        _ => fill(out_t, out_m, Eval::UNKNOWN),
    }
}

fn in_batch(
    layout: &Layout,
    batch: &StateBatch,
    profile: Profile,
    a: Slot,
    b: Slot,
    out_t: &mut [Truth],
    out_m: &mut [f64],
) {
    if layout.entity(a).role != Role::Body {
        return fill(out_t, out_m, Eval::UNKNOWN);
    }
    let eb = layout.entity(b);
    match eb.role {
        Role::Site => {
            let Some(h) = eb.half_extents else {
                return fill(out_t, out_m, Eval::UNKNOWN);
            };
            let (pa, pb, rb) = (batch.pos_cols(a), batch.pos_cols(b), batch.rot_cols(b));
            for i in 0..batch.len() {
                let e = match (pa.get(i), pb.get(i), rb.get(i)) {
                    (Some(pa), Some(ps), Some(rs)) => geom::in_site(&pa, &ps, &rs, &h),
                    _ => Eval::UNKNOWN,
                };
                put(out_t, out_m, i, e);
            }
        }
        Role::Body => {
            let c = batch.contact_view(a, b);
            let (pa, pb, rb) = (batch.pos_cols(a), batch.pos_cols(b), batch.rot_cols(b));
            for i in 0..batch.len() {
                let e = match pa.get(i) {
                    None => Eval::UNKNOWN,
                    Some(pa) => {
                        let body = match (pb.get(i), rb.get(i), eb.half_extents) {
                            (Some(pb), Some(rb), Some(hb)) => Some((pb, rb, hb)),
                            _ => None,
                        };
                        geom::in_body(profile, &pa, body.as_ref(), c.get(i))
                    }
                };
                put(out_t, out_m, i, e);
            }
        }
        _ => fill(out_t, out_m, Eval::UNKNOWN),
    }
}

pub(crate) fn joints_batch(
    layout: &Layout,
    batch: &StateBatch,
    x: Slot,
    which: joints::State,
    out_t: &mut [Truth],
    out_m: &mut [f64],
) {
    let e = layout.entity(x);
    let (Some(class), Some(js)) = (e.joint_class, e.joints.as_ref()) else {
        return fill(out_t, out_m, Eval::UNKNOWN);
    };
    let Some((t, all)) = which.test(&class) else {
        return fill(out_t, out_m, Eval::UNKNOWN);
    };
    for i in 0..batch.len() {
        let e = joints::quantify(&t, js.iter().map(|&j| batch.joint(i, j)), all);
        put(out_t, out_m, i, e);
    }
}

/// An event atom over every lane, each lane compared with the one initial state `s0`:
/// lane `i` gets [`events::eval_event`]`(layout, s0, lane i, ...)`.
#[allow(clippy::too_many_arguments)]
pub fn eval_event_batch(
    layout: &Layout,
    s0: &WorldState,
    batch: &StateBatch,
    pred: EventPred,
    args: &[Slot],
    th: &Thresholds,
    out_t: &mut [Truth],
    out_m: &mut [f64],
) {
    let n = batch.len();
    let (out_t, out_m) = (&mut out_t[..n], &mut out_m[..n]);
    if args.len() != pred.arity()
        || args
            .iter()
            .any(|&a| a as usize >= layout.len() || a as usize >= batch.slots())
    {
        return fill(out_t, out_m, Eval::UNKNOWN);
    }
    match pred {
        EventPred::Moved | EventPred::Lifted => {
            let Some(p0) = s0.position(args[0]) else {
                return fill(out_t, out_m, Eval::UNKNOWN);
            };
            let pa = batch.pos_cols(args[0]);
            for i in 0..n {
                let e = match pa.get(i) {
                    Some(pt) if pred == EventPred::Moved => events::moved(&p0, &pt, th.tau_move),
                    Some(pt) => events::lifted(&p0, &pt, th.tau_lift),
                    None => Eval::UNKNOWN,
                };
                put(out_t, out_m, i, e);
            }
        }
        EventPred::Near => {
            let (pa, pb) = (batch.pos_cols(args[0]), batch.pos_cols(args[1]));
            for i in 0..n {
                let e = match (pa.get(i), pb.get(i)) {
                    (Some(a), Some(b)) => events::near(&a, &b, th.tau_place),
                    _ => Eval::UNKNOWN,
                };
                put(out_t, out_m, i, e);
            }
        }
    }
}
