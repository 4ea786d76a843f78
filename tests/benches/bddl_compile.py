"""BEHAVIOR's Python `bddl` (3.6.0) doing what `evwm compile` does for a BEHAVIOR activity: read
the file, parse it (`bddl.parsing.parse_problem`) and compile its goal (`compile_state` with the
TrivialBackend, as `bddl.activity.get_goal_conditions` does). The peer of
tests/benches/compile_vs_bddl.sh, which runs it and sets PYTHONPATH to the bddl sdist.

  python3 bddl_compile.py FILE...             whole process: every file once, then exit
  python3 bddl_compile.py --reps N FILE...    in-process: one warm-up pass, then N timed passes
                                              over texts already in memory; prints files/s

Each FILE is an activity's `problem0.bddl`; the activity's name is its folder's name. A file bddl
rejects is counted, not fatal (none of bddl 3.6.0's 1,016 activities is)."""
import os
import sys
import time

from bddl.condition_evaluation import compile_state, create_scope
from bddl.parsing import parse_problem
from bddl.trivial_backend import TrivialBackend


def compile_one(backend, name, text):
    _, objects, _init, goal = parse_problem(name, 0, "omnigibson", predefined_problem=text)
    compile_state(goal, backend, scope=create_scope(objects), object_map=objects)


def main(argv):
    reps = 0
    if argv[:1] == ["--reps"]:
        reps = int(argv[1])
        argv = argv[2:]
    backend = TrivialBackend()
    names = [os.path.basename(os.path.dirname(os.path.abspath(p))) for p in argv]
    failed = 0
    if reps == 0:
        for name, path in zip(names, argv):
            with open(path) as f:
                text = f.read()
            try:
                compile_one(backend, name, text)
            except Exception:
                failed += 1
        print(f"bddl: {len(argv)} files, {failed} rejected", file=sys.stderr)
        return 1 if failed else 0
    texts = []
    for name, path in zip(names, argv):
        with open(path) as f:
            texts.append((name, f.read()))

    def one_pass():
        bad = 0
        for name, text in texts:
            try:
                compile_one(backend, name, text)
            except Exception:
                bad += 1
        return bad

    failed = one_pass()
    t = time.perf_counter()
    for _ in range(reps):
        one_pass()
    dt = time.perf_counter() - t
    print(f"{len(texts) * reps / dt:.0f} files/s ({len(texts)} files x {reps}, {failed} rejected)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
