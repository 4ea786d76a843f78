#!/usr/bin/env python3
"""Expected robustness of evwm's PDDL3 trajectory operators, computed by RTAMT.

RTAMT (https://github.com/nickovic/rtamt, `pip install rtamt`, tested with 0.4.10) is an
independent STL monitor. Each evwm operator is written as the STL formula it means (see
runtime/src/check/temporal.rs) and evaluated by RTAMT's offline discrete-time monitor over random
signals sampled once per second (t = 0, 1, ..., n-1), so evwm's bounds in seconds are RTAMT's
bounds in samples. The robustness at t = 0 is the constraint's value. Cases include windows that
run past the end of the log (RTAMT clips them to the samples that exist, as evwm does) and empty
windows (+inf for `always`, -inf for `eventually`/`once`).

Run from the repository root to regenerate (deterministic, seeded):
    python3 tests/data/temporal/generate.py > tests/data/temporal/expected.json
"""

import importlib.metadata
import json
import logging
import math
import random
import sys

import rtamt

logging.disable(logging.WARNING)
SEED = 20261213


def formulas(n):
    """(evwm operator, bounds, operands, RTAMT formula) for a signal of n samples."""
    end = n - 1
    out = [
        ("always", [], 1, "always(a)"),
        ("sometime", [], 1, "eventually(a)"),
        ("at-end", [], 1, f"eventually[{end},{end}](a)"),
        ("sometime-after", [], 2, "always((a) -> (eventually(b)))"),
        # Strictly before: once over [1, n] samples back; at t = 0 the window is empty (-inf).
        ("sometime-before", [], 2, f"always((a) -> (once[1,{n}](b)))"),
        ("at-most-once", [], 1, "always((a) -> (always((not(a)) -> (always(not(a))))))"),
    ]
    for t in sorted({1, 3, end, end + 2}):
        out.append(("within", [t], 1, f"eventually[0,{t}](a)"))
        out.append(("always-within", [t], 2, f"always((a) -> (eventually[0,{t}](b)))"))
    for t in sorted({0, 2, end - 1, end}):
        if t >= 0:
            # t_i > T on integer times: samples T+1 onwards (empty past the end: +inf).
            out.append(("hold-after", [t], 1, f"always[{t + 1},{n + 1}](a)"))
    for t1, t2 in [(0, 2), (1, 4), (2, end + 3), (end, end + 2)]:
        if t1 < t2:
            # T1 <= t_i < T2 on integer times: samples T1 .. T2-1.
            out.append(("hold-during", [t1, t2], 2 - 1, f"always[{t1},{t2 - 1}](a)"))
    return out


def rtamt_robustness(formula, a, b):
    spec = rtamt.StlDiscreteTimeSpecification()
    spec.declare_var("a", "float")
    spec.declare_var("b", "float")
    spec.declare_var("out", "float")
    spec.spec = "out = " + formula
    spec.parse()
    n = len(a)
    # RTAMT extends the lists it is given in place: hand it copies.
    result = spec.evaluate({"time": list(range(n)), "a": list(a), "b": list(b)})
    return result[0][1]


def num(x):
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def main():
    rng = random.Random(SEED)
    signals = []
    cases = []
    for k in range(24):
        n = rng.choice([2, 3, 5, 8, 13, 20])  # RTAMT 0.4 cannot evaluate one sample
        # Mostly well-separated values; some runs of constant sign so operators like
        # at-most-once and sometime-before see both outcomes.
        if k % 3 == 0:
            a = [round(rng.uniform(-1, 1), 6) for _ in range(n)]
        else:
            sign = 1
            a = []
            for _ in range(n):
                if rng.random() < 0.3:
                    sign = -sign
                a.append(round(sign * rng.uniform(0.01, 1), 6))
        b = [round(rng.uniform(-1, 1), 6) for _ in range(n)]
        signals.append({"times": list(range(n)), "a": a, "b": b})
        for op, bounds, arity, f in formulas(n):
            r = rtamt_robustness(f, a, b)
            cases.append(
                {
                    "signal": k,
                    "op": op,
                    "bounds": bounds,
                    "operands": arity,
                    "rtamt": f,
                    "robustness": num(r),
                }
            )
    json.dump(
        {
            "generator": "tests/data/temporal/generate.py",
            "rtamt": importlib.metadata.version("rtamt"),
            "seed": SEED,
            "signals": signals,
            "cases": cases,
        },
        sys.stdout,
        indent=None,
        separators=(",", ":"),
    )
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
