//! `(:constraints ...)` operators against two independent references:
//!
//! 1. RTAMT (an STL monitor in Python): `tests/data/temporal/generate.py` wrote the robustness of
//!    each operator's STL formula over random signals into `expected.json` (518 cases over 10
//!    operators, including windows past the end of the log and empty windows).
//! 2. A brute-force evaluator written here from the operators' quantifier definitions (no
//!    prefix/suffix tricks, no deques), over three-valued signals with unknown frames, one-frame
//!    logs and irregular times, which RTAMT cannot express.

use evwm_compiler::ast::TemporalOp;
use evwm_logs::check::temporal::evaluate;
use evwm_verify::eval::{and, not, or};
use evwm_verify::{Eval, Truth};
use serde_json::Value;
use std::path::Path;

fn op(name: &str) -> TemporalOp {
    TemporalOp::ALL
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, o)| *o)
        .unwrap_or_else(|| panic!("unknown operator {name}"))
}

fn number(v: &Value) -> f64 {
    match v {
        Value::String(s) if s == "inf" => f64::INFINITY,
        Value::String(s) if s == "-inf" => f64::NEG_INFINITY,
        v => v.as_f64().expect("a number"),
    }
}

fn signal(v: &Value) -> Vec<Eval> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| {
            let m = number(x);
            Eval::known(m > 0.0, m)
        })
        .collect()
}

#[test]
fn robustness_matches_rtamt() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/temporal/expected.json");
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let signals = doc["signals"].as_array().unwrap();
    let cases = doc["cases"].as_array().unwrap();
    assert!(cases.len() >= 100);
    let mut ops = std::collections::BTreeSet::new();
    let mut clipped = 0;
    for (k, c) in cases.iter().enumerate() {
        let s = &signals[c["signal"].as_u64().unwrap() as usize];
        let times: Vec<f64> = s["times"].as_array().unwrap().iter().map(number).collect();
        let a = signal(&s["a"]);
        let b = signal(&s["b"]);
        let args: Vec<&[Eval]> = [a.as_slice(), b.as_slice()]
            .into_iter()
            .take(c["operands"].as_u64().unwrap() as usize)
            .collect();
        let bounds: Vec<f64> = c["bounds"].as_array().unwrap().iter().map(number).collect();
        let name = c["op"].as_str().unwrap();
        ops.insert(name.to_string());
        let got = evaluate(op(name), &bounds, &times, &args);
        let want = number(&c["robustness"]);
        let same = if want.is_infinite() {
            got.value.margin == want
        } else {
            (got.value.margin - want).abs() <= 1e-9
        };
        assert!(
            same,
            "case {k}: {name} {bounds:?} ({}) over {} frames: evwm {} vs RTAMT {want}",
            c["rtamt"],
            times.len(),
            got.value.margin
        );
        // Known signals without ties: the verdict is the robustness's sign.
        assert_eq!(
            got.value.truth,
            Truth::from_bool(want > 0.0),
            "case {k}: {name} verdict"
        );
        if got.clipped {
            clipped += 1;
        }
    }
    assert_eq!(ops.len(), 10, "every operator is covered: {ops:?}");
    assert!(clipped > 20, "end-of-log windows are covered ({clipped})");
}

/// Brute force from the definitions, three-valued.
fn reference(op: TemporalOp, bounds: &[f64], ts: &[f64], args: &[&[Eval]]) -> Eval {
    let n = ts.len();
    let phi = args[0];
    let idx = |f: &dyn Fn(usize) -> bool| (0..n).filter(|&i| f(i)).collect::<Vec<_>>();
    let all = |ix: Vec<usize>, s: &[Eval]| and(ix.into_iter().map(|i| s[i]));
    let any = |ix: Vec<usize>, s: &[Eval]| or(ix.into_iter().map(|i| s[i]));
    match op {
        TemporalOp::Always => all(idx(&|_| true), phi),
        TemporalOp::Sometime => any(idx(&|_| true), phi),
        TemporalOp::AtEnd => phi[n - 1],
        TemporalOp::Within => any(idx(&|i| ts[i] <= bounds[0]), phi),
        TemporalOp::HoldAfter => all(idx(&|i| ts[i] > bounds[0]), phi),
        TemporalOp::HoldDuring => all(idx(&|i| ts[i] >= bounds[0] && ts[i] < bounds[1]), phi),
        TemporalOp::SometimeAfter => {
            and((0..n).map(|i| or([not(phi[i]), any(idx(&|j| j >= i), args[1])])))
        }
        TemporalOp::SometimeBefore => {
            and((0..n).map(|i| or([not(phi[i]), any(idx(&|j| j < i), args[1])])))
        }
        TemporalOp::AlwaysWithin => and((0..n).map(|i| {
            or([
                not(phi[i]),
                any(idx(&|j| j >= i && ts[j] <= ts[i] + bounds[0]), args[1]),
            ])
        })),
        // always(φ → always(¬φ → always ¬φ))
        TemporalOp::AtMostOnce => and((0..n).map(|i| {
            or([
                not(phi[i]),
                and((i..n).map(|k| or([phi[k], and((k..n).map(|l| not(phi[l])))]))),
            ])
        })),
    }
}

#[test]
fn three_valued_signals_match_brute_force() {
    let mut seed = 0x5eed_u64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for case in 0..3000 {
        let n = 1 + (next() * 12.0) as usize;
        let mut t = next();
        let ts: Vec<f64> = (0..n)
            .map(|_| {
                t += (next() * 4.0).floor() * 0.25;
                t
            })
            .collect();
        let mut sig = |p_unknown: f64| -> Vec<Eval> {
            (0..n)
                .map(|_| {
                    let m = (next() * 2.0 - 1.0) * 0.5;
                    if next() < p_unknown {
                        Eval::unknown(if next() < 0.5 { f64::NAN } else { m })
                    } else {
                        Eval::known(m > 0.0, m)
                    }
                })
                .collect()
        };
        let a = sig(0.2);
        let b = sig(0.2);
        let (name, o) = TemporalOp::ALL[case % TemporalOp::ALL.len()];
        let (nb, na) = o.shape();
        let mut bounds: Vec<f64> = (0..nb).map(|_| (next() * 16.0).floor() * 0.25).collect();
        bounds.sort_by(f64::total_cmp);
        let args: Vec<&[Eval]> = [a.as_slice(), b.as_slice()].into_iter().take(na).collect();
        let got = evaluate(o, &bounds, &ts, &args).value;
        let want = reference(o, &bounds, &ts, &args);
        assert_eq!(got.truth, want.truth, "case {case}: {name} {bounds:?}");
        assert!(
            got.margin == want.margin || (got.margin.is_nan() && want.margin.is_nan()),
            "case {case}: {name} {bounds:?} margin {} vs {}",
            got.margin,
            want.margin
        );
    }
}

#[test]
fn clipping_is_reported_only_for_windows_past_the_end() {
    let ts = [0.0, 0.5, 1.0];
    let yes = [Eval::known(true, 1.0); 3];
    let no = [Eval::known(false, -1.0); 3];
    let c = |o, b: &[f64], args: &[&[Eval]]| evaluate(o, b, &ts, args).clipped;
    assert!(!c(TemporalOp::Within, &[1.0], &[&yes]));
    assert!(c(TemporalOp::Within, &[1.5], &[&yes]));
    assert!(!c(TemporalOp::HoldDuring, &[0.0, 1.0], &[&yes]));
    assert!(c(TemporalOp::HoldDuring, &[0.5, 3.0], &[&yes]));
    assert!(c(TemporalOp::HoldAfter, &[1.0], &[&yes]));
    assert!(!c(TemporalOp::HoldAfter, &[0.5], &[&yes]));
    // always-within: only windows of frames where the trigger is not false count.
    assert!(!c(TemporalOp::AlwaysWithin, &[0.5], &[&no, &yes]));
    assert!(c(TemporalOp::AlwaysWithin, &[0.5], &[&yes, &yes]));
    assert!(!c(TemporalOp::Always, &[], &[&yes]));
    // An empty window past the end: vacuously true, and said to be clipped.
    let v = evaluate(TemporalOp::HoldAfter, &[5.0], &ts, &[&no]);
    assert_eq!(v.value.truth, Truth::True);
    assert!(v.clipped);
}
