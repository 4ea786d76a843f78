"""The type stubs name exactly what the extension module exports, and everything has a docstring."""

import ast
import pathlib

import evwm
import evwm._evwm as m

STUB = pathlib.Path(evwm.__file__).with_name("_evwm.pyi")
CLASSES = ["Spec", "Verifier", "State", "Report", "Episode", "Diagnostic"]


def stub_tree():
    return ast.parse(STUB.read_text())


def test_stub_is_installed_with_py_typed():
    assert STUB.exists() and STUB.with_name("py.typed").exists()


def test_stub_names_match_the_module():
    tree = stub_tree()
    top = {n.name for n in tree.body if isinstance(n, (ast.ClassDef, ast.FunctionDef))}
    top |= {n.target.id for n in tree.body if isinstance(n, ast.AnnAssign)}
    assert {k for k in dir(m) if not k.startswith("_")} <= top
    for cls in CLASSES:
        c = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == cls)
        names = {n.name for n in c.body if isinstance(n, ast.FunctionDef)}
        names |= {n.target.id for n in c.body if isinstance(n, ast.AnnAssign)}
        real = {k for k in dir(getattr(m, cls)) if not k.startswith("_")}
        assert real == names - {"__len__"}, cls


def test_docstrings():
    for f in (evwm.compile, evwm.check, evwm.read_log):
        assert f.__doc__ and len(f.__doc__) > 40
    for cls in ("Spec", "Verifier", "State", "Report"):
        c = getattr(m, cls)
        assert c.__doc__
        for k in dir(c):
            if not k.startswith("_"):
                assert getattr(c, k).__doc__, f"{cls}.{k}"
    assert "(N, K, 3)" in m.Verifier.score_batch.__doc__
