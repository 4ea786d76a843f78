#!/usr/bin/python3
"""The hybrid gate on training starts (the margin's fitting data, `train.json`'s `gate`) and on
the held-out windows it accepted (`eval-settle9.json`). usage: gate.py TRAIN_JSON EVAL_JSON"""
import json, sys

t = json.load(open(sys.argv[1]))
e = json.load(open(sys.argv[2]))
g = t["gate"]["samples"]
m = t["gate"]["margin"]
m = float("inf") if m is None else m
disc = [s for s in g if s["candidate_success"] != s["demo_success"]]
acc = [s for s in g if s["advantage"] >= m]
win = sum(s["candidate_success"] and not s["demo_success"] for s in acc)
loss = sum(s["demo_success"] and not s["candidate_success"] for s in acc)
# AUC of the advantage for "candidate better" against "demonstration better" (training).
cw = [s["advantage"] for s in disc if s["candidate_success"]]
dw = [s["advantage"] for s in disc if s["demo_success"]]
auc = (sum((a > b) + 0.5 * (a == b) for a in cw for b in dw) / (len(cw) * len(dw))
       if cw and dw else None)
print(f"margin {m:.3f}; training starts {len(g)}: advantage > 0 in "
      f"{sum(s['advantage'] > 0 for s in g)}, outcomes differ in {len(disc)} "
      f"(candidate better {len(cw)}, demonstration better {len(dw)}, AUC {auc}); "
      f"accepted {len(acc)}: +{win} −{loss}")
pw = e["per_window"]
acc = [w for w in pw if w["choice"] != "demo"]
win = sum(w["hybrid"][1] and not w["demo"][1] for w in acc)
loss = sum(w["demo"][1] and not w["hybrid"][1] for w in acc)
print(f"held-out: accepted {len(acc)} of {len(pw)}: +{win} −{loss} (with the tail)")
