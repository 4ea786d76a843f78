"""Shared fixtures: where the repository, ../shared and the `evwm` binary are.

The reference for labels and scores is the Rust side itself: `evwm label SPEC LOG --format
jsonl` (runtime/cli/src/cli/label.rs). The binary is $EVWM_BIN, else target/release/evwm.
"""

import json
import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[3]
SHARED = pathlib.Path(os.environ.get("EVWM_SHARED", REPO.parent / "shared"))
FIXTURES = SHARED / "fixtures" / "libero-logs"
LIBERO_GOAL = SHARED / "corpus" / "libero" / "libero_goal"
WINE_RACK = REPO / "specs" / "libero_goal" / "put_the_wine_bottle_on_the_rack.bddl"


def evwm_bin():
    b = pathlib.Path(os.environ.get("EVWM_BIN", REPO / "target" / "release" / "evwm"))
    if not b.exists():
        pytest.fail(f"the evwm binary is not at {b} (build it or set EVWM_BIN)")
    return b


def fixture_tasks():
    return sorted(p.name for p in FIXTURES.iterdir() if p.is_dir())


def fixture_logs(task):
    return sorted(p for p in (FIXTURES / task).iterdir() if p.suffix in (".mcap", ".jsonl"))


def evwm_label(spec, logs, tmp_path):
    """Run `evwm label` over `logs`: {log path: {"channels": [...], "frames": [record, ...]}}."""
    out = tmp_path / "labels.jsonl"
    cmd = [str(evwm_bin()), "label", str(spec), *map(str, logs), "--format", "jsonl", "-o", str(out)]
    subprocess.run(cmd, check=True, capture_output=True)
    logs_out = {}
    for line in out.read_text().splitlines():
        rec = json.loads(line)
        entry = logs_out.setdefault(rec["log"], {"channels": None, "frames": []})
        if rec["type"] == "schema":
            entry["channels"] = [c["name"] for c in rec["channels"]]
        else:
            entry["frames"].append(rec)
    return logs_out


def evwm_check_jsonl(spec, logs):
    """`evwm check --format jsonl`: {log path: [frame record, ...]}."""
    cmd = [str(evwm_bin()), "check", "--format", "jsonl", str(spec), *map(str, logs)]
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode in (0, 1), p.stderr
    out = {}
    for line in p.stdout.splitlines():
        rec = json.loads(line)
        out.setdefault(rec["log"], []).append(rec)
    return out


@pytest.fixture(scope="session")
def shared():
    if not FIXTURES.is_dir():
        pytest.fail(f"../shared is missing: {FIXTURES} not found")
    return SHARED
