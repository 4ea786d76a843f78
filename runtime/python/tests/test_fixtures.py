"""Labels and scores from Python equal the Rust side's (`evwm label`) on every frame of every
shared LIBERO fixture episode; `evwm.check` equals `evwm check --format jsonl`."""

import math

import numpy as np
import pytest

import evwm
from conftest import LIBERO_GOAL, evwm_check_jsonl, evwm_label, fixture_logs, fixture_tasks


def same(a, b):
    """Exact equality, NaN (Python) equal to null (JSON)."""
    if b is None:
        return math.isnan(a)
    return a == b


@pytest.mark.parametrize("task", fixture_tasks())
def test_labels_and_scores_equal_evwm_label(task, tmp_path, shared):
    spec = evwm.compile(LIBERO_GOAL / f"{task}.bddl")
    logs = fixture_logs(task)
    ref = evwm_label(spec.origin, logs, tmp_path)
    frames = 0
    for log in logs:
        r = ref[str(log)]
        ep = evwm.read_log(log)
        v = spec.verifier(profile="libero", scene=ep.scene)
        assert v.schema == r["channels"]
        assert len(ep.frames) == len(r["frames"])
        s0 = v.state(ep.frames[0])
        all_events = []
        for f, want in zip(ep.frames, r["frames"]):
            st = v.state(f)
            ev = v.labels(s0, st)
            assert ev.dtype == np.float64 and ev.shape == (len(v.schema),)
            bad = [(v.schema[c], x, y) for c, (x, y) in enumerate(zip(ev, want["events"])) if not same(x, y)]
            assert not bad, (log, want["frame"], bad)
            s = v.score(ev)
            for k, x in want["score"].items():
                assert same(s[k], x), (log, want["frame"], k, s[k], x)
            all_events.append(ev)
            frames += 1
        # The batched event scorer gives the same terms.
        batch = v.score_events(np.array(all_events))
        for i, want in enumerate(r["frames"]):
            for k, x in want["score"].items():
                assert same(batch[k][i], x)
    assert frames > 0


@pytest.mark.parametrize("task", fixture_tasks())
def test_check_equals_evwm_check(task, shared):
    spec = evwm.compile(LIBERO_GOAL / f"{task}.bddl")
    logs = fixture_logs(task)
    ref = evwm_check_jsonl(spec.origin, logs)
    for log in logs:
        rep = evwm.check(spec, log, profile="libero", compare_labels=True)
        want = ref[str(log)]
        assert rep.frames == len(want) == len(rep.goal_values) == len(rep)
        assert list(rep.times) == [w["t"] for w in want]
        assert rep.goal_values == [w["goal"]["value"] for w in want]
        for m, w in zip(rep.goal_margins, want):
            assert same(m, w["goal"]["margin"])
        atoms = rep.atoms
        assert list(atoms) == spec.atoms
        for key, a in atoms.items():
            assert a["values"] == [w["atoms"][key]["value"] for w in want]
            assert all(same(m, w["atoms"][key]["margin"]) for m, w in zip(a["margins"], want))
        # LIBERO's own labels agree with evwm's on every frame (README: 0 disagreements).
        assert rep.labels["disagree"] == 0 and rep.labels["compared"] > 0
        assert rep.summary["log"] == str(log)
        assert rep.outcome in ("pass", "fail")
        assert rep.satisfied == (rep.goal_values[-1] is True)
