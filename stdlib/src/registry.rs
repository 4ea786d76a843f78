//! The primitive predicates, one row each: name, arity, scalar kernel, batch kernel and the
//! event channels the verifier derives from an atom of it — read by kernel resolution
//! ([`Primitive::resolve`]), evaluation on one state ([`crate::kernels::eval_atom`]) and on a
//! batch ([`crate::batch::eval_atom_batch`]), and the verifier's schema builder, the way
//! `jaq-std` lists its natives. Adding a primitive means its kernel (in `kernels/`), its row
//! here (and its variant beside the row) and its signature line in the domain file.
//!
//! Symbolic predicates (the omnigibson domain's, read from a state's facts) are not rows: any
//! predicate the layout registers resolves to [`Primitive::Symbolic`] with its slot.

use crate::batch::{self, StateBatch};
pub use crate::kernels::Primitive;
use crate::kernels::{geom, joints, shape, symbolic, up_atom, Eval, Profile, Truth};
use crate::world::{DomainKind, Layout, Slot, WorldState};

/// A primitive's verdict and margin on one state (`prim` is the row's own primitive, or the
/// symbolic predicate with its slot).
pub type ScalarKernel = fn(&Layout, &WorldState, Profile, Primitive, &[Slot]) -> Eval;
/// The same over every lane of a batch, into `out_t[i]`, `out_m[i]` (each lane the scalar
/// kernel's verdict).
pub type BatchKernel =
    fn(&Layout, &StateBatch, Profile, Primitive, &[Slot], &mut [Truth], &mut [f64]);

/// The event channels the verifier's schema derives from a goal atom of a primitive
/// (`docs/VERIFIER.md`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channels {
    /// `On`/`In(x, t)`: b `placed(x, t)`; r the margin scaled by `tau_place`, `dist(x, t)`,
    /// `progress(x, t)`; q the contact the placement needs.
    Placement,
    /// `At(x, g)`: the atom is its own proxy; r the margin scaled by the goal radius,
    /// `dist(x, g)`, `progress(x, g)`.
    Reach,
    /// `Open`/`Close`/`TurnOn`/`TurnOff(x)`: b the joint event, r the margin scaled by `tau_j`,
    /// q the joint progress.
    Articulation(joints::State),
    /// `Up(x)`: b `lifted(x)`, r the margin scaled by `tau_lift`.
    Lift,
    /// `ShapeMatches(x, t)`: its own proxy; r the margin scaled by `tau_chamfer`,
    /// `chamfer(x, t)`, `chamfer_progress(x, t)`.
    Shape,
    /// Contact and event atoms: their own proxies, nothing more.
    Itself,
    /// Symbolic atoms: the verdict only.
    Verdict,
}

/// One primitive's row.
#[derive(Clone, Copy)]
pub struct PrimitiveDef {
    /// Its name in the domain file (lower case).
    pub name: &'static str,
    pub prim: Primitive,
    /// The number of arguments, `None` for any.
    pub arity: Option<usize>,
    pub scalar: ScalarKernel,
    pub batch: BatchKernel,
    pub channels: Channels,
}

const fn row(
    name: &'static str,
    prim: Primitive,
    arity: Option<usize>,
    scalar: ScalarKernel,
    batch: BatchKernel,
    channels: Channels,
) -> PrimitiveDef {
    PrimitiveDef {
        name,
        prim,
        arity,
        scalar,
        batch,
        channels,
    }
}

use joints::State as J;
use Channels as C;
use Primitive as P;

/// Every primitive of the geometric domains (robosuite, navigation, deformable).
pub const PRIMITIVES: &[PrimitiveDef] = &[
    row("on", P::On, Some(2), on, batch::on_kernel, C::Placement),
    row("in", P::In, Some(2), inside, batch::in_kernel, C::Placement),
    row(
        "open",
        P::Open,
        Some(1),
        joint,
        joint_batch,
        C::Articulation(J::Open),
    ),
    row(
        "close",
        P::Close,
        Some(1),
        joint,
        joint_batch,
        C::Articulation(J::Close),
    ),
    row(
        "turnon",
        P::TurnOn,
        Some(1),
        joint,
        joint_batch,
        C::Articulation(J::TurnOn),
    ),
    row(
        "turnoff",
        P::TurnOff,
        Some(1),
        joint,
        joint_batch,
        C::Articulation(J::TurnOff),
    ),
    row("up", P::Up, Some(1), up, batch::up_kernel, C::Lift),
    row(
        "incontact",
        P::InContact,
        Some(2),
        contact,
        batch::contact_kernel,
        C::Itself,
    ),
    row("at", P::At, Some(2), at, batch::at_kernel, C::Reach),
    row(
        "shape_matches",
        P::ShapeMatches,
        Some(2),
        shape_matches,
        batch::shape_kernel,
        C::Shape,
    ),
    row(
        "moved",
        P::Event,
        None,
        unknown,
        batch::unknown_kernel,
        C::Itself,
    ),
    row(
        "lifted",
        P::Event,
        None,
        unknown,
        batch::unknown_kernel,
        C::Itself,
    ),
    row(
        "near",
        P::Event,
        None,
        unknown,
        batch::unknown_kernel,
        C::Itself,
    ),
];

/// The row of every symbolic predicate.
const SYMBOLIC: PrimitiveDef = row(
    "<symbolic>",
    P::Event,
    None,
    symbolic_atom,
    batch::symbolic_kernel,
    C::Verdict,
);

impl Primitive {
    /// The kernel for predicate `name` in `layout`'s domain; `None` when there is none (a
    /// symbolic predicate the layout has not registered, or an unknown geometric one).
    pub fn resolve(layout: &Layout, name: &str) -> Option<Primitive> {
        match layout.domain {
            DomainKind::Symbolic => layout.predicate_slot(name).map(Primitive::Symbolic),
            DomainKind::Geometric => PRIMITIVES.iter().find(|d| d.name == name).map(|d| d.prim),
        }
    }

    /// This primitive's row (for [`Primitive::Event`], the first event row: the three share
    /// everything but the name).
    pub fn def(self) -> &'static PrimitiveDef {
        match self {
            Primitive::Symbolic(_) => &SYMBOLIC,
            p => PRIMITIVES.iter().find(|d| d.prim == p).unwrap_or(&SYMBOLIC),
        }
    }

    /// The number of arguments, `None` for symbolic and event predicates (any).
    pub fn arity(self) -> Option<usize> {
        self.def().arity
    }
}

/// Evaluate one atom with its row's scalar kernel. A wrong arity or a slot outside `layout`
/// gives unknown.
pub fn eval_atom(
    layout: &Layout,
    st: &WorldState,
    profile: Profile,
    prim: Primitive,
    args: &[Slot],
) -> Eval {
    if args.iter().any(|&a| a as usize >= layout.len()) {
        return Eval::UNKNOWN;
    }
    (prim.def().scalar)(layout, st, profile, prim, args)
}

/// One atom over every lane of `batch` with its row's batch kernel: `out_t[i]`, `out_m[i]` are
/// what [`eval_atom`] gives on lane `i`. Event predicates are unknown here (see
/// [`batch::eval_event_batch`]). The output slices must be `batch.len()` long.
pub fn eval_atom_batch(
    layout: &Layout,
    batch: &StateBatch,
    profile: Profile,
    prim: Primitive,
    args: &[Slot],
    out_t: &mut [Truth],
    out_m: &mut [f64],
) {
    let n = batch.len();
    let (out_t, out_m) = (&mut out_t[..n], &mut out_m[..n]);
    if args
        .iter()
        .any(|&a| a as usize >= layout.len() || a as usize >= batch.slots())
    {
        out_t.fill(Truth::Unknown);
        out_m.fill(f64::NAN);
        return;
    }
    (prim.def().batch)(layout, batch, profile, prim, args, out_t, out_m)
}

fn on(l: &Layout, st: &WorldState, p: Profile, _: Primitive, args: &[Slot]) -> Eval {
    match *args {
        [a, b] => geom::on(l, st, p, a, b),
        _ => Eval::UNKNOWN,
    }
}

fn inside(l: &Layout, st: &WorldState, p: Profile, _: Primitive, args: &[Slot]) -> Eval {
    match *args {
        [a, b] => geom::inside(l, st, p, a, b),
        _ => Eval::UNKNOWN,
    }
}

fn up(l: &Layout, st: &WorldState, _: Profile, _: Primitive, args: &[Slot]) -> Eval {
    match *args {
        [a] => up_atom(l, st, a),
        _ => Eval::UNKNOWN,
    }
}

fn contact(_: &Layout, st: &WorldState, _: Profile, _: Primitive, args: &[Slot]) -> Eval {
    match *args {
        [a, b] => geom::contact_term(st.in_contact(a, b)),
        _ => Eval::UNKNOWN,
    }
}

fn at(l: &Layout, st: &WorldState, _: Profile, _: Primitive, args: &[Slot]) -> Eval {
    match *args {
        [a, g] => match (st.position(a), st.position(g)) {
            (Some(pa), Some(pg)) => geom::at(&pa, &pg, l.tau_g),
            _ => Eval::UNKNOWN,
        },
        _ => Eval::UNKNOWN,
    }
}

fn shape_matches(l: &Layout, st: &WorldState, _: Profile, _: Primitive, args: &[Slot]) -> Eval {
    match *args {
        [r, g] => shape::eval(
            l,
            |s| st.position(s),
            r,
            g,
            &mut Vec::new(),
            &mut Vec::new(),
        ),
        _ => Eval::UNKNOWN,
    }
}

fn joint(l: &Layout, st: &WorldState, _: Profile, prim: Primitive, args: &[Slot]) -> Eval {
    match (args, prim.def().channels) {
        (&[x], Channels::Articulation(which)) => joints::articulated(l, st, x, which),
        _ => Eval::UNKNOWN,
    }
}

#[allow(clippy::too_many_arguments)]
fn joint_batch(
    l: &Layout,
    b: &StateBatch,
    _: Profile,
    prim: Primitive,
    args: &[Slot],
    out_t: &mut [Truth],
    out_m: &mut [f64],
) {
    match (args, prim.def().channels) {
        (&[x], Channels::Articulation(which)) => batch::joints_batch(l, b, x, which, out_t, out_m),
        _ => {
            out_t.fill(Truth::Unknown);
            out_m.fill(f64::NAN);
        }
    }
}

fn symbolic_atom(_: &Layout, st: &WorldState, _: Profile, prim: Primitive, args: &[Slot]) -> Eval {
    match prim {
        Primitive::Symbolic(p) => symbolic(st, p, args),
        _ => Eval::UNKNOWN,
    }
}

fn unknown(_: &Layout, _: &WorldState, _: Profile, _: Primitive, _: &[Slot]) -> Eval {
    Eval::UNKNOWN
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_row_per_name_and_each_primitive_finds_its_own_row() {
        for (i, d) in PRIMITIVES.iter().enumerate() {
            assert!(
                PRIMITIVES[..i].iter().all(|e| e.name != d.name),
                "{} twice",
                d.name
            );
            if d.prim != Primitive::Event {
                assert_eq!(d.prim.def().name, d.name);
            }
        }
    }

    #[test]
    fn every_geometric_predicate_of_the_stdlib_domains_has_a_row() {
        // Every predicate a geometric stdlib domain declares without a `:derived` body is a
        // primitive: it must have a kernel.
        let (set, _) = crate::domain_set();
        for name in ["robosuite", "navigation", "deformable"] {
            let d = set.get(name).expect("stdlib domain");
            for (p, sig) in &d.predicates {
                if sig.derived.is_some() {
                    continue;
                }
                assert!(
                    PRIMITIVES.iter().any(|r| r.name == p.as_str()),
                    "{name}: predicate `{p}` has no row in the registry"
                );
                let row = PRIMITIVES.iter().find(|r| r.name == p.as_str()).unwrap();
                if let Some(n) = row.arity {
                    assert_eq!(sig.params.len(), n, "{name}: `{p}`'s arity");
                }
            }
        }
    }
}
