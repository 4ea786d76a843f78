"""Throughput of BEHAVIOR's Python `bddl` (pip install bddl) on the shared corpus's 40 activities:
parse_problem, and parse_problem plus goal compilation (compile_state with the TrivialBackend, the
way bddl's own Conditions/get_goal_conditions do it). Run: python3 docs/bench/bddl_python.py"""
import glob, os, time
from bddl.parsing import parse_problem
from bddl.condition_evaluation import compile_state, create_scope
from bddl.trivial_backend import TrivialBackend

here = os.path.dirname(os.path.abspath(__file__))
files = sorted(glob.glob(os.path.join(here, "../../../shared/corpus/behavior/*/problem0.bddl")))
texts = [(f.split(os.sep)[-2], open(f).read()) for f in files]
backend = TrivialBackend()

def parse_only():
    for name, text in texts:
        parse_problem(name, 0, "omnigibson", predefined_problem=text)

def parse_and_compile():
    for name, text in texts:
        _, objects, _init, goal = parse_problem(name, 0, "omnigibson", predefined_problem=text)
        compile_state(goal, backend, scope=create_scope(objects), object_map=objects)

for label, fn in [("parse_problem", parse_only), ("parse_problem + compile_state(goal)", parse_and_compile)]:
    fn()
    reps = 20
    t = time.perf_counter()
    for _ in range(reps):
        fn()
    dt = time.perf_counter() - t
    print(f"{label}: {len(texts) * reps / dt:,.0f} files/s ({len(texts)} files x {reps})")

# bddl's public API, the way BEHAVIOR's own code loads an activity: Conditions (parses the
# domain file and the problem), then the object scope and the compiled goal.
from bddl.activity import Conditions, get_goal_conditions, get_object_scope

def public_api():
    for name, text in texts:
        conds = Conditions(name, 0, "omnigibson", predefined_problem=text)
        get_goal_conditions(conds, backend, get_object_scope(conds))

public_api()
reps = 20
t = time.perf_counter()
for _ in range(reps):
    public_api()
dt = time.perf_counter() - t
print(f"Conditions + get_goal_conditions (bddl.activity API): {len(texts) * reps / dt:,.0f} files/s ({len(texts)} files x {reps})")
