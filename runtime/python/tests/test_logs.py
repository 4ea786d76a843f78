"""Corrupt and truncated logs raise evwm.LogError with the byte offset; the frames read before
the break stay readable on the exception."""

import pytest

import evwm
from conftest import FIXTURES, LIBERO_GOAL

TASK = "put_the_bowl_on_the_stove"
JSONL = FIXTURES / TASK / "episode_07_teleport.jsonl"
MCAP = FIXTURES / TASK / "episode_07_teleport.mcap"
SPEC = LIBERO_GOAL / f"{TASK}.bddl"


def test_corrupt_jsonl_raises_with_its_offset(tmp_path, shared):
    lines = JSONL.read_bytes().splitlines(keepends=True)
    good = b"".join(lines[:11])  # the scene and 10 frames
    bad = tmp_path / "corrupt.jsonl"
    bad.write_bytes(good + b'{"type": "frame", "t": oops}\n' + b"".join(lines[11:]))
    with pytest.raises(evwm.LogError) as ei:
        evwm.check(SPEC, bad)
    e = ei.value
    assert e.offset == len(good)
    assert e.path == str(bad)
    assert e.frames_read == 10
    assert f"byte offset {len(good)}" in str(e)
    assert e.report.frames == 10 and len(e.report.goal_values) == 10
    assert e.report.outcome == "error"
    assert e.report.error["offset"] == len(good)
    # The partial frames agree with the intact log's first frames.
    whole = evwm.check(SPEC, JSONL)
    assert e.report.goal_values == whole.goal_values[:10]
    with pytest.raises(evwm.LogError) as ei:
        evwm.read_log(bad)
    assert ei.value.offset == len(good)
    assert len(ei.value.episode.frames) == 10 and ei.value.episode.scene is not None


def test_truncated_mcap_raises_with_an_offset_inside_the_file(tmp_path, shared):
    data = MCAP.read_bytes()
    cut = tmp_path / "truncated.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    with pytest.raises(evwm.LogError) as ei:
        evwm.check(SPEC, cut)
    e = ei.value
    assert 0 < e.offset <= len(data) * 2 // 3
    assert e.report.frames == e.frames_read
    assert isinstance(e, evwm.Error)


def test_missing_log_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        evwm.check(SPEC, tmp_path / "nope.mcap")
    with pytest.raises(FileNotFoundError):
        evwm.read_log(tmp_path / "nope.mcap")


def test_check_takes_spec_text_or_path(shared):
    a = evwm.check(SPEC, MCAP)
    b = evwm.check(evwm.compile(SPEC), MCAP, profile="strict")
    assert a.frames == b.frames == 31
    assert a.goal_values[-1] is True
    assert a.format == "mcap"
    with pytest.raises(ValueError, match="profile"):
        evwm.check(SPEC, MCAP, profile="nope")
