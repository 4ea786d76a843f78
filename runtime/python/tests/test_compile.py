"""evwm.compile: specs that compile, and errors with the right location and structure."""

import pathlib

import pytest

import evwm
from conftest import LIBERO_GOAL, REPO, WINE_RACK

DEMO = """(define (problem demo)
  (:domain robosuite)
  (:objects wine_bottle_1 - wine_bottle plate_1 - plate)
  (:init)
  (:goal (And (On wine_botle_1 plate_1) (Open plate_1))))
"""


def test_compile_path_and_text_agree():
    a = evwm.compile(WINE_RACK)
    b = evwm.compile(str(WINE_RACK))
    c = evwm.compile(WINE_RACK.read_text())
    assert a.name == b.name == c.name == "put_the_wine_bottle_on_the_rack"
    assert a.domain == "robosuite"
    assert a.atoms == c.atoms
    assert "(on wine_bottle_1 wine_rack_1_top_region)" in a.atoms
    assert a.origin == str(WINE_RACK) and c.origin == "<string>"
    assert "goal:" in a.summary()
    assert a.to_json()["format"].startswith("evwm.")


def test_corpus_specs_compile_with_their_warnings(shared):
    for p in sorted(LIBERO_GOAL.glob("*.bddl")):
        s = evwm.compile(p)
        # The libero_goal files reference regions on the undeclared bowl_drainer_1.
        assert len(s.warnings) == 2, p
        assert all(w.severity == "warning" for w in s.warnings)


def test_error_is_rendered_with_location_and_structured():
    with pytest.raises(evwm.SpecError) as ei:
        evwm.compile(DEMO)
    e = ei.value
    msg = str(e)
    assert "error[E0303]: unknown name `wine_botle_1`" in msg
    assert "--> <string>:5:19" in msg
    assert "^^^^^^^^^^^^" in msg
    assert "help: did you mean `wine_bottle_1`?" in msg
    codes = [(d.code, d.severity, d.line, d.column) for d in e.diagnostics]
    assert codes == [("E0303", "error", 5, 19), ("E0400", "error", 5, 47)]
    d = e.diagnostics[0]
    assert DEMO[d.offset : d.end_offset] == "wine_botle_1"
    assert d.help == "did you mean `wine_bottle_1`?"
    assert d.file == "<string>"
    assert "5:19" in d.rendered
    assert isinstance(e, evwm.Error)


def test_error_in_a_file_names_the_file(tmp_path):
    p = tmp_path / "demo.bddl"
    p.write_text(DEMO)
    with pytest.raises(evwm.SpecError) as ei:
        evwm.compile(p)
    assert f"--> {p}:5:19" in str(ei.value)
    assert ei.value.diagnostics[0].file == str(p)


def test_invalid_utf8_is_located():
    text = DEMO.encode().replace(b"plate_1)", b"plate_\xff)", 1)
    with pytest.raises(evwm.SpecError) as ei:
        evwm.compile(text)
    d = ei.value.diagnostics[0]
    assert d.code == "E0103"
    assert d.offset == text.index(b"\xff")


def test_missing_file_is_an_os_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        evwm.compile(tmp_path / "nope.bddl")
    with pytest.raises(TypeError):
        evwm.compile(42)


def test_domains_are_added_and_checked():
    dom = """(define (domain tiny)
  (:requirements :typing)
  (:types thing - category)
  (:predicates (shiny ?x - thing)))
"""
    prob = """(define (problem p) (:domain tiny) (:objects a - thing) (:init) (:goal (and (shiny a))))"""
    s = evwm.compile(prob, domains=[dom])
    assert s.domain == "tiny"
    assert s.atoms == ["(shiny a)"]
    bad = REPO / "tests" / "data" / "compile" / "domain_err" / "duplicate_predicate.bddl"
    with pytest.raises(evwm.SpecError) as ei:
        evwm.compile(prob, domains=[bad])
    assert ei.value.diagnostics and ei.value.diagnostics[0].file == str(bad)
    with pytest.raises(ValueError):
        evwm.compile(prob, domains=str(bad))
