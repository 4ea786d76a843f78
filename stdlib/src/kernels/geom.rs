//! Geometric kernels of the robosuite domain: `On`, `In`, `Up` and contact.
//!
//! Positions are body origins for objects and fixtures and site centres for sites; a site has
//! an orientation matrix `R` (site frame to world) and half-sizes `h`. The formulas are LIBERO's
//! (`../shared/SEMANTICS.md`), evaluated with the same operations in the same order.
//!
//! | atom | true iff (`libero`) | margin |
//! |---|---|---|
//! | `On(a, b)`, b a body | z_b ≤ z_a, contact(a, b), ‖xy_a − xy_b‖ < 0.03 | min(z_a − z_b, 0.03 − ‖xy_a − xy_b‖, contact) |
//! | `On(a, s)`, s a site | d = R·(p_a − p_s): h_z − 0.005 < d_z < h_z + 0.10, \|d_x\| < h_x, \|d_y\| < h_y; contact(a, parent) if s has one | min(d_z − (h_z − 0.005), h_z + 0.10 − d_z, h_x − \|d_x\|, h_y − \|d_y\|, contact) |
//! | `In(a, s)`, s a site | e = \|R·h\|, lb = p_s − e (lb_z − 0.01), ub = p_s + e: lb < p_a < ub | min over axes of min(p_a − lb, ub − p_a) |
//! | `In(a, b)`, b a body | false without contact; unknown with contact (LIBERO raises) | −0.01 without contact, NaN otherwise |
//! | `Up(a)` | z_a ≥ 1.0 | z_a − 1.0 |
//! | `InContact(a, b)` | contact(a, b) | ±0.01 |
//! | `At(a, g)` (navigation) | ‖p_a − p_g‖ < τ_g (the spec's `tau_g`, default 0.5) | τ_g − ‖p_a − p_g‖ |
//!
//! The contact term of a margin is −[`CONTACT_MARGIN`] when a required contact is absent and is
//! left out when it is present (it never caps a geometric margin). Metres throughout.
//!
//! `strict` differs in two places: `On(a, zone)` to a workspace zone (a site with no parent)
//! also needs a in contact with the zone's target (the table) when a is an object (fixtures are
//! attached to the world and have no contacts to report, so they keep LIBERO's test); `In(a, b)` to a body is contact(a, b) and p_a
//! strictly inside b's box (half-extents from the scene, in b's frame: lb = p_b − \|R_b·h_b\|,
//! ub = p_b + \|R_b·h_b\|), unknown when the scene gives b no box.

use super::{Eval, Profile, Truth};
use crate::table::{
    CONTACT_MARGIN, IN_SITE_Z_SLACK, ON_SITE_ABOVE, ON_SITE_BELOW, ON_XY_TOLERANCE, UP_HEIGHT,
};
use crate::world::{Layout, Role, Slot, WorldState};
use nalgebra::{Matrix3, Vector3};

type V3 = Vector3<f64>;
type M3 = Matrix3<f64>;

/// A geometric test's outcome combined with a required contact (`Some(true)` when none is
/// required). Kleene: a failed geometric test is false whatever the contact.
pub fn with_contact(geo: bool, margin: f64, contact: Option<bool>) -> Eval {
    match contact {
        Some(true) => Eval::known(geo, margin),
        Some(false) => Eval::known(false, margin.min(-CONTACT_MARGIN)),
        None if !geo => Eval::known(false, margin),
        None => Eval::unknown(margin),
    }
}

/// `InContact(a, b)` as an atom.
pub fn contact_term(contact: Option<bool>) -> Eval {
    match contact {
        Some(b) => Eval::known(b, if b { CONTACT_MARGIN } else { -CONTACT_MARGIN }),
        None => Eval::UNKNOWN,
    }
}

/// `On(a, b)`, b an object or fixture.
pub fn on_body(pa: &V3, pb: &V3, contact: Option<bool>) -> Eval {
    let dz = pa.z - pb.z;
    let (dx, dy) = (pb.x - pa.x, pb.y - pa.y);
    let dxy = (dx * dx + dy * dy).sqrt();
    let geo = pb.z <= pa.z && dxy < ON_XY_TOLERANCE;
    with_contact(geo, dz.min(ON_XY_TOLERANCE - dxy), contact)
}

/// `On(a, s)`, s a site with centre `ps`, matrix `rs` and half-sizes `h`; `contact` is the
/// required contact (`Some(true)` when none is required).
pub fn on_site(pa: &V3, ps: &V3, rs: &M3, h: &V3, contact: Option<bool>) -> Eval {
    let d = rs * (pa - ps);
    let lo = h.z - ON_SITE_BELOW;
    let hi = h.z + ON_SITE_ABOVE;
    let geo = lo < d.z && d.z < hi && d.x.abs() < h.x && d.y.abs() < h.y;
    let margin = (d.z - lo)
        .min(hi - d.z)
        .min(h.x - d.x.abs())
        .min(h.y - d.y.abs());
    with_contact(geo, margin, contact)
}

/// `In(a, s)`, s a site: the point p_a strictly inside the world box p_s ± |R·h|, the lower z
/// bound lowered by 0.01.
pub fn in_site(pa: &V3, ps: &V3, rs: &M3, h: &V3) -> Eval {
    let e = (rs * h).abs();
    let ub = ps + e;
    let mut lb = ps - e;
    lb.z -= IN_SITE_Z_SLACK;
    in_box(pa, &lb, &ub)
}

/// `lb < p < ub` on every axis; margin min over axes of min(p − lb, ub − p).
pub fn in_box(p: &V3, lb: &V3, ub: &V3) -> Eval {
    let mut ok = true;
    let mut margin = f64::INFINITY;
    for i in 0..3 {
        ok &= p[i] > lb[i] && p[i] < ub[i];
        margin = margin.min(p[i] - lb[i]).min(ub[i] - p[i]);
    }
    Eval::known(ok, margin)
}

/// `In(a, b)`, b an object or fixture, as LIBERO computes it: false without contact, and with
/// contact LIBERO raises (containment is not defined for objects), so unknown.
pub fn in_body_libero(contact: Option<bool>) -> Eval {
    match contact {
        Some(false) => Eval::known(false, -CONTACT_MARGIN),
        _ => Eval::UNKNOWN,
    }
}

/// `In(a, b)`, b a body with box half-sizes `hb` in its frame `rb` (strict profile).
pub fn in_body_strict(pa: &V3, pb: &V3, rb: &M3, hb: &V3, contact: Option<bool>) -> Eval {
    let e = (rb * hb).abs();
    let r = in_box(pa, &(pb - e), &(pb + e));
    with_contact(r.truth == Truth::True, r.margin, contact)
}

/// `In(a, b)`, b a body, under `profile`: LIBERO's rule, or (strict) containment in b's box
/// `(p_b, R_b, h_b)` when the scene gives one, false without contact when it does not.
pub fn in_body(
    profile: Profile,
    pa: &V3,
    body: Option<&(V3, M3, V3)>,
    contact: Option<bool>,
) -> Eval {
    match profile {
        Profile::Libero => in_body_libero(contact),
        Profile::Strict => match body {
            Some((pb, rb, hb)) => in_body_strict(pa, pb, rb, hb, contact),
            None if contact == Some(false) => Eval::known(false, -CONTACT_MARGIN),
            None => Eval::UNKNOWN,
        },
    }
}

/// Which contact `On(a, s)` needs when `s` is a site: the profile's contact rule, written once
/// for the scalar and the batch kernels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SiteContact {
    /// Contact of `a` with this entity (the site's parent; strict: a zone's target, the table).
    With(Slot),
    /// No contact needed.
    NotNeeded,
    /// A contact is needed but the scene names nothing to touch: the verdict cannot be true.
    Unknowable,
}

/// The contact rule of `On(a, site)`.
pub fn site_contact(layout: &Layout, profile: Profile, a: Slot, site: Slot) -> SiteContact {
    let es = layout.entity(site);
    match (es.parent, profile) {
        (Some(p), _) => SiteContact::With(p),
        (None, Profile::Libero) => SiteContact::NotNeeded,
        // Fixtures are attached to the world: the simulator reports no contacts for them, and
        // their placement is by construction, so they keep LIBERO's test.
        (None, Profile::Strict) if layout.entity(a).fixture => SiteContact::NotNeeded,
        (None, Profile::Strict) => match es.target {
            Some(t) => SiteContact::With(t),
            None => SiteContact::Unknowable,
        },
    }
}

/// `At(a, g)`: the agent within `tau` of the goal's position.
pub fn at(pa: &V3, pg: &V3, tau: f64) -> Eval {
    let d = (pa - pg).norm();
    Eval::known(d < tau, tau - d)
}

/// `Up(a)`: z_a ≥ 1.0.
pub fn up(pa: &V3) -> Eval {
    Eval::known(pa.z >= UP_HEIGHT, pa.z - UP_HEIGHT)
}

/// `On(a, b)` on a state, dispatching on b's role.
pub fn on(layout: &Layout, st: &WorldState, profile: Profile, a: Slot, b: Slot) -> Eval {
    if layout.entity(a).role != Role::Body {
        return Eval::UNKNOWN;
    }
    let Some(pa) = st.position(a) else {
        return Eval::UNKNOWN;
    };
    let eb = layout.entity(b);
    match eb.role {
        Role::Body => match st.position(b) {
            Some(pb) => on_body(&pa, &pb, st.in_contact(a, b)),
            None => Eval::UNKNOWN,
        },
        Role::Site => {
            let (Some(ps), Some(rs), Some(h)) = (st.position(b), st.rotation(b), eb.half_extents)
            else {
                return Eval::UNKNOWN;
            };
            let contact = match site_contact(layout, profile, a, b) {
                SiteContact::With(c) => st.in_contact(a, c),
                SiteContact::NotNeeded => Some(true),
                SiteContact::Unknowable => None,
            };
            on_site(&pa, &ps, &rs, &h, contact)
        }
        _ => Eval::UNKNOWN,
    }
}

/// `In(a, b)` on a state, dispatching on b's role.
pub fn inside(layout: &Layout, st: &WorldState, profile: Profile, a: Slot, b: Slot) -> Eval {
    if layout.entity(a).role != Role::Body {
        return Eval::UNKNOWN;
    }
    let Some(pa) = st.position(a) else {
        return Eval::UNKNOWN;
    };
    let eb = layout.entity(b);
    match eb.role {
        Role::Site => match (st.position(b), st.rotation(b), eb.half_extents) {
            (Some(ps), Some(rs), Some(h)) => in_site(&pa, &ps, &rs, &h),
            _ => Eval::UNKNOWN,
        },
        Role::Body => {
            let body = match (st.position(b), st.rotation(b), eb.half_extents) {
                (Some(pb), Some(rb), Some(hb)) => Some((pb, rb, hb)),
                _ => None,
            };
            in_body(profile, &pa, body.as_ref(), st.in_contact(a, b))
        }
        _ => Eval::UNKNOWN,
    }
}
