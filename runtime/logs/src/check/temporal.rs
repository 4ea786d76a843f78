//! PDDL3 trajectory operators over a recorded episode, with robustness.
//!
//! Each `(:constraints ...)` formula is one operator over state formulas (operators do not nest),
//! evaluated once over the whole episode from its first frame. Its operands are given as
//! signals: one [`Eval`] per frame, with the frames' log times. Verdicts are Kleene
//! three-valued and margins are STL robustness, combined with the interpreter's own
//! [`and`]/[`or`]/[`not`] (min/max skipping unknown margins, implication `max(−a, b)`):
//!
//! | operator | meaning over frames i (times tᵢ) | robustness |
//! |---|---|---|
//! | `always φ` | φ at every frame | minᵢ φᵢ |
//! | `sometime φ` | φ at some frame | maxᵢ φᵢ |
//! | `at-end φ` | φ at the last frame | φₙ₋₁ |
//! | `within T φ` | φ at some frame with tᵢ ≤ T | max over tᵢ ≤ T |
//! | `hold-after T φ` | φ at every frame with tᵢ > T | min over tᵢ > T |
//! | `hold-during T1 T2 φ` | φ at every frame with T1 ≤ tᵢ < T2 | min over that window |
//! | `sometime-after φ ψ` | whenever φ, then ψ at that frame or later | minᵢ max(−φᵢ, max_{j≥i} ψⱼ) |
//! | `sometime-before φ ψ` | whenever φ, ψ held at some earlier frame | minᵢ max(−φᵢ, max_{j<i} ψⱼ) |
//! | `always-within T φ ψ` | whenever φ, ψ within T seconds (tⱼ − tᵢ ≤ T, j ≥ i) | minᵢ max(−φᵢ, max_{j≥i, tⱼ≤tᵢ+T} ψⱼ) |
//! | `at-most-once φ` | φ holds during at most one contiguous run of frames: `always(φ → always(¬φ → always ¬φ))` | minᵢ max(−φᵢ, min_{k≥i} max(φₖ, min_{l≥k} −φₗ)) |
//!
//! Empty windows follow the connectives: an empty `min` is true (+∞), an empty `max` false
//! (−∞). Times are seconds of log time (each frame's `t`); a frame whose time goes backwards is
//! taken at the time before it. A bounded window that extends past the last frame is clipped to
//! the frames that exist, and [`TemporalValue::clipped`] says so.
//!
//! Every operator runs in O(n) (sliding windows use monotone deques), so constraints scale to
//! long logs; the operand signals themselves are O(n) memory.

use evwm_compiler::ast::TemporalOp;
use evwm_stdlib::kernels::{Eval, Truth};
use evwm_verify::eval::{and, not, or};
use std::collections::VecDeque;

/// The value of one trajectory operator over an episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TemporalValue {
    pub value: Eval,
    /// Some bounded window runs past the last frame (it was clipped to the frames that exist).
    pub clipped: bool,
}

/// Evaluate `op` with `bounds` (seconds) over operand signals `args` (one value per frame,
/// each as long as `times`). Wrong shapes give unknown; nothing panics.
pub fn evaluate(op: TemporalOp, bounds: &[f64], times: &[f64], args: &[&[Eval]]) -> TemporalValue {
    let n = times.len();
    let unknown = TemporalValue {
        value: Eval::UNKNOWN,
        clipped: false,
    };
    let (nb, na) = op.shape();
    if bounds.len() != nb || args.len() != na || args.iter().any(|a| a.len() != n) {
        return unknown;
    }
    if n == 0 {
        return unknown;
    }
    // Nondecreasing times.
    let mut ts = Vec::with_capacity(n);
    let mut hi = f64::NEG_INFINITY;
    for &t in times {
        hi = if t.is_nan() { hi } else { hi.max(t) };
        ts.push(hi);
    }
    let last_t = ts[n - 1];
    let phi = args[0];
    let plain = |value| TemporalValue {
        value,
        clipped: false,
    };
    match op {
        TemporalOp::Always => plain(and(phi.iter().copied())),
        TemporalOp::Sometime => plain(or(phi.iter().copied())),
        TemporalOp::AtEnd => plain(phi[n - 1]),
        TemporalOp::Within => {
            let t = bounds[0];
            TemporalValue {
                value: or((0..n).filter(|&i| ts[i] <= t).map(|i| phi[i])),
                clipped: t > last_t,
            }
        }
        TemporalOp::HoldAfter => {
            let t = bounds[0];
            TemporalValue {
                value: and((0..n).filter(|&i| ts[i] > t).map(|i| phi[i])),
                clipped: t >= last_t,
            }
        }
        TemporalOp::HoldDuring => {
            let (t1, t2) = (bounds[0], bounds[1]);
            TemporalValue {
                value: and((0..n)
                    .filter(|&i| ts[i] >= t1 && ts[i] < t2)
                    .map(|i| phi[i])),
                clipped: t2 > last_t,
            }
        }
        TemporalOp::SometimeAfter => {
            let psi = args[1];
            let mut later = Eval::new(Truth::False, f64::NEG_INFINITY);
            let mut acc = Eval::new(Truth::True, f64::INFINITY);
            for i in (0..n).rev() {
                later = or([later, psi[i]]);
                acc = and([acc, or([not(phi[i]), later])]);
            }
            plain(acc)
        }
        TemporalOp::SometimeBefore => {
            let psi = args[1];
            let mut before = Eval::new(Truth::False, f64::NEG_INFINITY);
            let mut acc = Eval::new(Truth::True, f64::INFINITY);
            for i in 0..n {
                acc = and([acc, or([not(phi[i]), before])]);
                before = or([before, psi[i]]);
            }
            plain(acc)
        }
        TemporalOp::AlwaysWithin => {
            let psi = args[1];
            let span = bounds[0];
            let windows = sliding_max(psi, &ts, span);
            let mut acc = Eval::new(Truth::True, f64::INFINITY);
            let mut clipped = false;
            for i in 0..n {
                acc = and([acc, or([not(phi[i]), windows[i]])]);
                if phi[i].truth != Truth::False && ts[i] + span > last_t {
                    clipped = true;
                }
            }
            TemporalValue {
                value: acc,
                clipped,
            }
        }
        TemporalOp::AtMostOnce => {
            // G(k) = min_{l≥k} ¬φ, H(i) = min_{k≥i} (φₖ ∨ G(k)), result = minᵢ (¬φᵢ ∨ H(i)).
            let top = Eval::new(Truth::True, f64::INFINITY);
            let (mut g, mut h, mut acc) = (top, top, top);
            for i in (0..n).rev() {
                g = and([g, not(phi[i])]);
                h = and([h, or([phi[i], g])]);
                acc = and([acc, or([not(phi[i]), h])]);
            }
            plain(acc)
        }
    }
}

/// For each i, the Kleene `or` of `xs[j]` over j ≥ i with `ts[j] ≤ ts[i] + span` (`ts`
/// nondecreasing): truth and margin maxima are taken separately with monotone deques, as
/// [`or`] takes them.
fn sliding_max(xs: &[Eval], ts: &[f64], span: f64) -> Vec<Eval> {
    let n = xs.len();
    let mut out = vec![Eval::new(Truth::False, f64::NEG_INFINITY); n];
    let mut truths: VecDeque<usize> = VecDeque::new();
    let mut margins: VecDeque<usize> = VecDeque::new();
    let mut r = 0; // next index to enter the window
    for i in 0..n {
        while r < n && ts[r] <= ts[i] + span {
            while truths.back().is_some_and(|&b| xs[b].truth <= xs[r].truth) {
                truths.pop_back();
            }
            truths.push_back(r);
            if !xs[r].margin.is_nan() {
                while margins
                    .back()
                    .is_some_and(|&b| xs[b].margin <= xs[r].margin)
                {
                    margins.pop_back();
                }
                margins.push_back(r);
            }
            r += 1;
        }
        while truths.front().is_some_and(|&f| f < i) {
            truths.pop_front();
        }
        while margins.front().is_some_and(|&f| f < i) {
            margins.pop_front();
        }
        let truth = truths.front().map_or(Truth::False, |&f| xs[f].truth);
        // As in [`or`], margins that are NaN are skipped (an all-NaN window gives −∞).
        let margin = margins.front().map_or(f64::NEG_INFINITY, |&f| xs[f].margin);
        out[i] = Eval::new(truth, margin);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute_window(xs: &[Eval], ts: &[f64], span: f64) -> Vec<Eval> {
        (0..xs.len())
            .map(|i| {
                or((i..xs.len())
                    .filter(|&j| ts[j] <= ts[i] + span)
                    .map(|j| xs[j]))
            })
            .collect()
    }

    #[test]
    fn sliding_max_matches_brute_force() {
        let mut seed = 7u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as f64 / (1u64 << 31) as f64
        };
        for _ in 0..200 {
            let n = 1 + (next() * 30.0) as usize;
            let mut t = 0.0;
            let mut ts = Vec::new();
            let mut xs = Vec::new();
            for _ in 0..n {
                t += (next() * 3.0).floor() * 0.5;
                ts.push(t);
                let m = next() * 2.0 - 1.0;
                xs.push(if next() < 0.2 {
                    Eval::UNKNOWN
                } else {
                    Eval::known(m > 0.0, m)
                });
            }
            let span = (next() * 4.0).floor() * 0.5;
            let a = sliding_max(&xs, &ts, span);
            let b = brute_window(&xs, &ts, span);
            for (x, y) in a.iter().zip(&b) {
                assert_eq!(x.truth, y.truth);
                assert!(x.margin == y.margin || (x.margin.is_nan() && y.margin.is_nan()));
            }
        }
    }

    #[test]
    fn shapes_and_empty_logs_are_unknown() {
        let v = evaluate(TemporalOp::Always, &[], &[], &[&[]]);
        assert_eq!(v.value.truth, Truth::Unknown);
        let v = evaluate(
            TemporalOp::Within,
            &[],
            &[0.0],
            &[&[Eval::known(true, 1.0)]],
        );
        assert_eq!(v.value.truth, Truth::Unknown);
    }
}
