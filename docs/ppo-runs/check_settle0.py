#!/usr/bin/python3
"""Check that a `--settle 0` evaluation equals the `--settle 9` run's window-end column, window
for window. usage: check_settle0.py PREFIX SEED..."""
import json, sys

prefix = sys.argv[1]
for s in sys.argv[2:]:
    a = json.load(open(f"{prefix}-s{s}.eval-settle9.json"))["per_window"]
    b = json.load(open(f"{prefix}-s{s}.eval-settle0.json"))["per_window"]
    same = len(a) == len(b) and all(
        x["seed"] == y["seed"] and x["choice"] == y["choice"]
        and all(x[k][0] == y[k][0] == y[k][1] for k in ("demo", "top1", "hybrid", "oracle"))
        for x, y in zip(a, b))
    print(f"seed {s}: settle 0 == settle 9's window-end column: {same}")
