#!/usr/bin/env python3
"""A NumPy CEM planner over wine-bottle placements, scored by evwm's compiled verifier.

    python3 examples/python/cem_wine_rack.py [--iterations 10] [--candidates 300] [--seed 0]

The task is specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl: the goal is
(On wine_bottle_1 wine_rack_1_top_region). Each CEM iteration draws candidate bottle positions
from a Gaussian, imagines the end-effector 5 cm above the bottle and a contact with the rack
when the bottle rests in the rack's top region (a planner's contact model), and scores all
candidates with one ``Verifier.score_batch`` call (labeler + score terms, as
examples/score_candidates.rs does in Rust); the best 10% refit the Gaussian.

``Verifier.goal_batch`` evaluates the goal alone (the compiled program, no labeler channels).
Beside it, the same predicate in pure Python: LIBERO's own ``check_success`` path
(libero_reference.py: LIBERO 0.1.1's and robosuite 1.4's code for ``On(obj, site)``, MuJoCo
replaced by arrays holding what it would: body positions, the site frame, a contact list of 14
points) and once more with plain floats (SEMANTICS.md's rule, no NumPy). Both are checked
against evwm's ``success`` channel on every candidate, then everything is timed side by side.
"""

import argparse
import pathlib
import time

import numpy as np

import evwm
import libero_reference

REPO = pathlib.Path(__file__).resolve().parents[2]
SPEC = REPO / "specs" / "libero_goal" / "put_the_wine_bottle_on_the_rack.bddl"

# The tabletop at rest (the poses LIBERO's wine-rack scene records), as examples/score_candidates.rs.
POSES = {
    "wine_bottle_1": [-0.2, -0.05, 0.91],
    "akita_black_bowl_1": [-0.09, 0.0, 0.898],
    "plate_1": [0.05, -0.02, 0.9025],
    "cream_cheese_1": [-0.05, 0.13, 0.909],
    "wooden_cabinet_1": [0.03, -0.24, 0.905],
    "flat_stove_1": [-0.41, 0.21, 0.905],
    "wine_rack_1": [-0.252, -0.2626, 0.92],
    "main_table_wine_bottle_region": [-0.2, -0.05, 0.895],
    "main_table_akita_black_bowl_region": [-0.09, 0.0, 0.895],
    "main_table_plate_region": [0.05, -0.02, 0.895],
    "main_table_cream_cheese_region": [-0.05, 0.13, 0.895],
    "robot0_eef": [-0.1, -0.1, 1.2],
}
# The rack's top region is tilted: its site frame as MuJoCo reports it (row-major).
SITE_POS = [-0.252069, -0.182619, 1.13745]
SITE_ROT = [-1.0, 0.0, 0.0, 0.0, -0.461749, -0.887011, 0.0, -0.887011, 0.461749]
# wine_rack_1_top_region's half-size in the LIBERO-goal scene (SEMANTICS.md).
SITE_HALF = [0.10087, 0.022, 0.00251]


def initial_frame():
    poses = {k: {"pos": p} for k, p in POSES.items()}
    poses["wine_rack_1_top_region"] = {"pos": SITE_POS, "rot": SITE_ROT}
    return {"t": 0.0, "poses": poses, "contacts": []}


# ---- LIBERO's predicate in pure Python ------------------------------------------------------


def on_plain(bottle, contact):
    """The same predicate with plain floats (no NumPy): the fastest pure Python."""
    px, py, pz = bottle[0] - SITE_POS[0], bottle[1] - SITE_POS[1], bottle[2] - SITE_POS[2]
    r = SITE_ROT
    dx = r[0] * px + r[1] * py + r[2] * pz
    dy = r[3] * px + r[4] * py + r[5] * pz
    dz = r[6] * px + r[7] * py + r[8] * pz
    hx, hy, hz = SITE_HALF
    return hz - 0.005 < dz < hz + 0.10 and abs(dx) < hx and abs(dy) < hy and contact


# ---- the planner ------------------------------------------------------------------------------


def contact_model(bottle):
    """A planner's imagined contact: the bottle rests on the rack when it is within 3 cm of the
    rack's top region box (in the site frame)."""
    d = (bottle - np.array(SITE_POS)) @ np.array(SITE_ROT).reshape(3, 3).T
    h = np.array(SITE_HALF)
    return (np.abs(d[:, 0]) < h[0] + 0.03) & (np.abs(d[:, 1]) < h[1] + 0.03) & (d[:, 2] < h[2] + 0.03)


def propose(rng, mean, std, n):
    bottle = rng.normal(mean, std, size=(n, 3))
    eef = bottle + np.array([0.0, 0.0, 0.05])
    positions = np.ascontiguousarray(np.stack([bottle, eef], axis=1))  # (N, 2, 3)
    contacts = contact_model(bottle)[:, None]  # (N, 1)
    return positions, contacts


def cem(v, s0, rng, iterations, n, elite_frac=0.1):
    mean = np.array(POSES["wine_bottle_1"])
    std = np.array([0.2, 0.2, 0.2])
    history = []
    for it in range(iterations):
        positions, contacts = propose(rng, mean, std, n)
        s = v.score_batch(
            s0,
            positions=positions,
            entities=["wine_bottle_1", "robot0_eef"],
            contacts=contacts,
            contact_pairs=[("wine_bottle_1", "wine_rack_1")],
        )
        elite = np.argsort(-s["total"])[: max(2, int(n * elite_frac))]
        mean = positions[elite, 0].mean(axis=0)
        std = positions[elite, 0].std(axis=0) + 1e-4
        history.append((it, float(s["total"].max()), float(s["total"].mean())))
    return mean, history


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--iterations", type=int, default=10)
    ap.add_argument("--candidates", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=50, help="timing repetitions")
    a = ap.parse_args()

    spec = evwm.compile(SPEC)
    v = spec.verifier(profile="libero", scene={"entities": {"robot0_eef": {"kind": "agent"}}})
    s0 = v.state(initial_frame())
    rng = np.random.default_rng(a.seed)

    mean, history = cem(v, s0, rng, a.iterations, a.candidates)
    for it, best, avg in history:
        print(f"iteration {it}: best S {best:.4f}, mean S {avg:.4f}")
    final = v.score_batch(
        s0,
        positions=np.array([[mean, mean + [0, 0, 0.05]]]),
        entities=["wine_bottle_1", "robot0_eef"],
        contacts=contact_model(mean[None])[:, None],
        contact_pairs=[("wine_bottle_1", "wine_rack_1")],
        events=True,
    )
    success = final["events"][0, v.index("success")]
    print(f"CEM mean bottle position: ({mean[0]:.4f}, {mean[1]:.4f}, {mean[2]:.4f}), "
          f"S {final['total'][0]:.4f}, success {success}")

    # The pure-Python predicate agrees with evwm's success channel on every candidate.
    positions, contacts = propose(np.random.default_rng(a.seed + 1), np.array(SITE_POS), [0.08, 0.03, 0.03], 3000)
    ev = v.score_batch(
        s0, positions=positions, entities=["wine_bottle_1", "robot0_eef"], contacts=contacts,
        contact_pairs=[("wine_bottle_1", "wine_rack_1")], events=True,
    )["events"][:, v.index("success")]
    env, libero_contacts = libero_reference.wine_rack_env(SITE_POS, SITE_ROT, SITE_HALF)
    bottle_id = env.obj_body_id["wine_bottle_1"]

    def libero_states(ps, cs):
        """Per candidate: MuJoCo's body_xpos and contact list, as LIBERO would read them."""
        out = []
        for p, c in zip(ps, cs):
            xpos = np.zeros_like(env.sim.data.body_xpos)
            xpos[bottle_id] = p[0]
            con = libero_contacts(bool(c[0]))
            out.append((xpos, con))
        return out

    def libero_check(states):
        data = env.sim.data
        out = []
        for xpos, con in states:
            data.body_xpos, data.contact, data.ncon = xpos, con, len(con)
            out.append(env._check_success())
        return out

    libero = libero_check(libero_states(positions, contacts))
    plain = [on_plain(p[0].tolist(), bool(c[0])) for p, c in zip(positions, contacts)]
    agree = sum((e == 1.0) == l == q for e, l, q in zip(ev, libero, plain))
    print(f"pure-Python On vs evwm success: {agree}/{len(ev)} candidates agree "
          f"({int(sum(libero))} succeed)")
    assert agree == len(ev)

    # ---- timing, one sitting ----
    timings = {}
    it_n = a.iterations * a.candidates
    draws = [propose(rng, mean, [0.05] * 3, a.candidates) for _ in range(a.iterations)]
    kw = dict(entities=["wine_bottle_1", "robot0_eef"], contact_pairs=[("wine_bottle_1", "wine_rack_1")])

    def best(one):
        """``one(k)`` handles iteration k's 300 candidates. Each iteration is timed on its own,
        ``repeat`` times: the decision's best time is the sum over iterations of each one's
        best wall time (short calls are seldom preempted, so this is what a quiet core gives),
        and beside it the sum of the median CPU times of this thread (the scoring runs on the
        calling thread with the GIL released)."""
        walls = [[] for _ in draws]
        cpus = [[] for _ in draws]
        for k in range(len(draws)):
            one(k)
        for _ in range(a.repeat):
            for k in range(len(draws)):
                t, c = time.perf_counter(), time.thread_time()
                one(k)
                cpus[k].append(time.thread_time() - c)
                walls[k].append(time.perf_counter() - t)
        return sum(map(min, walls)), sum(float(np.median(c)) for c in cpus)

    timings["evwm score_batch"] = best(lambda k: v.score_batch(s0, positions=draws[k][0], contacts=draws[k][1], **kw))
    timings["evwm goal_batch"] = best(lambda k: v.goal_batch(s0, positions=draws[k][0], contacts=draws[k][1], **kw))
    libero_draws = [libero_states(p, c) for p, c in draws]
    timings["LIBERO check_success"] = best(lambda k: libero_check(libero_draws[k]))
    plain_draws = [(p[:, 0].tolist(), c[:, 0].tolist()) for p, c in draws]

    def plain(k):
        ps, cs = plain_draws[k]
        for p, c in zip(ps, cs):
            on_plain(p, c)

    timings["plain-float On"] = best(plain)

    print(f"\ntiming: {a.iterations} iterations x {a.candidates} candidates = {it_n} states, "
          f"best wall (median CPU) of {a.repeat}, per iteration, summed")
    full, goal = timings["evwm score_batch"], timings["evwm goal_batch"]
    for k, (lo, cpu) in timings.items():
        ratio = "" if k.startswith("evwm") else (
            f"  ({lo / goal[0]:.0f}x ({cpu / goal[1]:.0f}x) goal_batch, "
            f"{lo / full[0]:.1f}x ({cpu / full[1]:.1f}x) score_batch)")
        print(f"  {k:<24} {lo * 1e3:8.3f} ms ({cpu * 1e3:.3f}) = {lo / it_n * 1e6:6.3f} us/state{ratio}")


if __name__ == "__main__":
    main()
