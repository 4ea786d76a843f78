#!/usr/bin/python3
"""Summarise `evwm ppo eval --format json` outputs over policy seeds: mean, 95% CI
(t over the seeds), per-seed counts. usage: summarise.py PREFIX SEED... (reads
PREFIX-s<SEED>.eval-settle9.json, PREFIX-s<SEED>.train.json)"""
import json, math, statistics, sys

T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776}
prefix, seeds = sys.argv[1], sys.argv[2:]
ev = [json.load(open(f"{prefix}-s{s}.eval-settle9.json")) for s in seeds]
tr = [json.load(open(f"{prefix}-s{s}.train.json")) for s in seeds]
rows = [("demonstration replay", "demo", "with_tail"),
        ("deployable hybrid without the settle tail", "hybrid_top2", "without_tail"),
        ("PPO top-1 with the tail", "ppo_top1", "with_tail"),
        ("top-2 ranked-scorer hybrid with the tail", "hybrid_top2", "with_tail"),
        ("Oracle@32 with the tail", "oracle", "with_tail"),
        ("(demonstration replay without the tail)", "demo", "without_tail"),
        ("(PPO top-1 without the tail)", "ppo_top1", "without_tail"),
        ("(Oracle@32 without the tail)", "oracle", "without_tail")]
def ci(xs):
    m = statistics.fmean(xs)
    if len(xs) < 2:
        return f"{m:.1f}"
    h = T975[len(xs) - 1] * statistics.stdev(xs) / math.sqrt(len(xs))
    return f"{m:.1f} ({max(0, m - h):.1f}–{min(100, m + h):.1f})"
for name, k, col in rows:
    xs = [e[k][col] for e in ev]
    print(f"| {name} | {ci(xs)} | {' / '.join(map(str, xs))} |")
print("hybrid accepted", [e["hybrid_accepted"] for e in ev], "margins", [e["margin"] for e in ev])
for s, t, e in zip(seeds, tr, ev):
    tm = t["timing"]
    print(f"seed {s}: train {tm['train_seconds']:.0f} s, {tm['sim_windows']} windows, "
          f"{tm['windows_per_second']:.1f} windows/s, start states {tm['start_states_seconds']:.1f} s, "
          f"scorer+gate {tm['scorer_and_gate_seconds']:.1f} s, demo training success "
          f"{t['demo_training_success']:.3f}; eval {e['eval_seconds']:.0f} s "
          f"(+ {e['start_states_seconds']:.0f} s start states)")
