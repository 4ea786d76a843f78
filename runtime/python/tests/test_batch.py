"""score_batch equals looping labels + score over the same candidate states; bad shapes and
dtypes raise ValueError naming the argument; one Verifier scores from many threads."""

import concurrent.futures

import numpy as np
import pytest

import evwm
from conftest import FIXTURES, LIBERO_GOAL, WINE_RACK

RACK_SITE_ROT = [-1.0, 0.0, 0.0, 0.0, -0.461749, -0.887011, 0.0, -0.887011, 0.461749]
POSES = {
    "wine_bottle_1": [-0.2, -0.05, 0.91],
    "akita_black_bowl_1": [-0.09, 0.0, 0.898],
    "plate_1": [0.05, -0.02, 0.9025],
    "cream_cheese_1": [-0.05, 0.13, 0.909],
    "wooden_cabinet_1": [0.03, -0.24, 0.905],
    "flat_stove_1": [-0.41, 0.21, 0.905],
    "wine_rack_1": [-0.252, -0.2626, 0.92],
    "main_table_wine_bottle_region": [-0.2, -0.05, 0.895],
    "robot0_eef": [-0.1, -0.1, 1.2],
}
SITE = [-0.252069, -0.182619, 1.13745]


def s0_frame(contacts=()):
    poses = {k: {"pos": p} for k, p in POSES.items()}
    poses["wine_rack_1_top_region"] = {"pos": SITE, "rot": RACK_SITE_ROT}
    return {"t": 0.0, "poses": poses, "contacts": [list(c) for c in contacts]}


@pytest.fixture(scope="module")
def v():
    spec = evwm.compile(WINE_RACK)
    return spec.verifier(scene={"entities": {"robot0_eef": {"kind": "agent"}}})


def loop_scores(v, s0, frames):
    out = {k: [] for k in ("total", "task", "semantic", "physical", "uncertainty")}
    events = []
    for f in frames:
        ev = v.labels(s0, v.state(f))
        events.append(ev)
        for k, x in v.score(ev).items():
            out[k].append(x)
    return {k: np.array(x) for k, x in out.items()}, np.array(events)


def assert_same(a, b):
    np.testing.assert_array_equal(a, b)  # NaN equals NaN here


def candidates(rng, n, dtype):
    """Bottle and end-effector positions around the rack's top region, half in contact."""
    bottle = np.array(SITE) + rng.uniform(-0.12, 0.12, size=(n, 3))
    eef = bottle + rng.uniform(-0.08, 0.08, size=(n, 3))
    pos = np.stack([bottle, eef], axis=1).astype(dtype)
    contact = rng.random((n, 1)) < 0.5
    return pos, contact


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_score_batch_equals_looping_score(v, dtype):
    rng = np.random.default_rng(7)
    s0 = v.state(s0_frame())
    for n in (1, 17, 300):
        pos, contact = candidates(rng, n, dtype)
        got = v.score_batch(
            s0,
            positions=pos,
            entities=["wine_bottle_1", "robot0_eef"],
            contacts=contact,
            contact_pairs=[("wine_bottle_1", "wine_rack_1")],
            events=True,
        )
        frames = []
        for i in range(n):
            f = s0_frame([("wine_bottle_1", "wine_rack_1")] if contact[i, 0] else [])
            f["poses"]["wine_bottle_1"] = {"pos": pos[i, 0].astype(np.float64).tolist()}
            f["poses"]["robot0_eef"] = {"pos": pos[i, 1].astype(np.float64).tolist()}
            frames.append(f)
        want, events = loop_scores(v, s0, frames)
        for k in want:
            assert got[k].shape == (n,) and got[k].dtype == np.float64
            assert_same(got[k], want[k])
        assert got["events"].shape == (n, len(v.schema))
        assert_same(got["events"], events)
        assert_same(v.score_events(got["events"])["total"], want["total"])
    # Some candidates succeed, some do not: the test covers both branches.
    succ = got["events"][:, v.index("success")]
    assert 0 < (succ == 1).sum() < n


def test_every_entity_orientations_quaternions_and_unknowns(v):
    rng = np.random.default_rng(1)
    s0 = v.state(s0_frame([("wine_bottle_1", "wine_rack_1")]))
    n, e = 40, len(v.entities)
    base = np.nan_to_num(s0.positions, nan=0.0)
    pos = base[None] + rng.normal(0, 0.02, size=(n, e, 3))
    pos[3, v.entities.index("plate_1")] = np.nan  # unknown position
    q = rng.normal(size=(n, 1, 4))
    q[5] = 0.0  # a zero quaternion: unknown orientation
    # positions for every entity, a quaternion for the bottle (two calls: K differs).
    got = v.score_batch(s0, positions=pos, events=True)
    got_q = v.score_batch(s0, orientations=q, entities=["wine_bottle_1"], events=True)
    frames, frames_q = [], []
    for i in range(n):
        f = s0_frame([("wine_bottle_1", "wine_rack_1")])
        for k, name in enumerate(v.entities):
            if np.isnan(pos[i, k]).any():
                f["poses"].pop(name, None)
            else:
                rot = f["poses"].get(name, {}).get("rot")
                f["poses"][name] = {"pos": pos[i, k].tolist(), **({"rot": rot} if rot else {})}
        frames.append(f)
        g = s0_frame([("wine_bottle_1", "wine_rack_1")])
        g["poses"]["wine_bottle_1"]["quat_wxyz"] = q[i, 0].tolist()
        frames_q.append(g)
    want, events = loop_scores(v, s0, frames)
    assert_same(got["events"], events)
    assert_same(got["total"], want["total"])
    want_q, events_q = loop_scores(v, s0, frames_q)
    assert_same(got_q["events"], events_q)


def test_contacts_false_removes_a_base_contact_and_base_differs_from_s0(v):
    s0 = v.state(s0_frame())
    on_rack = s0_frame([("wine_bottle_1", "wine_rack_1")])
    # d = R (p - s) = (0, 0, 0.02): 2 cm above the tilted site, inside its box.
    on_rack["poses"]["wine_bottle_1"] = {"pos": [SITE[0], SITE[1] - 0.887011 * 0.02, SITE[2] + 0.461749 * 0.02]}
    base = v.state(on_rack)
    pair = [("wine_bottle_1", "wine_rack_1")]
    c = np.array([[True], [False]])
    pos = np.array([[[-0.1, -0.1, 1.2]], [[-0.1, -0.1, 1.2]]])
    got = v.score_batch(s0, positions=pos, entities=["robot0_eef"], contacts=c, contact_pairs=pair, base=base, events=True)
    frames = []
    for i in range(2):
        f = s0_frame(pair if c[i, 0] else [])
        f["poses"]["wine_bottle_1"] = on_rack["poses"]["wine_bottle_1"]
        frames.append(f)
    want, events = loop_scores(v, s0, frames)
    assert_same(got["events"], events)
    success = got["events"][:, v.index("success")]
    assert list(success) == [1.0, 0.0]
    # Cached buffers are rebuilt when the base changes.
    again = v.score_batch(s0, positions=pos, entities=["robot0_eef"], contacts=c, contact_pairs=pair, events=True)
    assert list(again["events"][:, v.index("success")]) == [0.0, 0.0]


def test_joints_batch_equals_loop(shared):
    task = "open_the_middle_drawer_of_the_cabinet"
    spec = evwm.compile(LIBERO_GOAL / f"{task}.bddl")
    ep = evwm.read_log(FIXTURES / task / "episode_07_teleport.jsonl")
    v = spec.verifier(scene=ep.scene)
    s0 = v.state(ep.frames[0])
    rng = np.random.default_rng(3)
    n = 64
    q = rng.uniform(-0.2, 0.05, size=(n, len(v.joints)))
    q[0, 0] = np.nan
    got = v.score_batch(s0, joints=q, events=True)
    frames = []
    for i in range(n):
        f = dict(ep.frames[0])
        f["joints"] = {name: q[i, j] for j, name in enumerate(v.joints) if not np.isnan(q[i, j])}
        frames.append(f)
    want, events = loop_scores(v, s0, frames)
    assert_same(got["events"], events)
    assert_same(got["total"], want["total"])
    sub = v.score_batch(s0, joints=q[:, 1:2].copy(), joint_names=v.joints[1:2])
    assert sub["total"].shape == (n,)


def test_threads_share_one_verifier(v):
    s0 = v.state(s0_frame())
    rng = np.random.default_rng(11)
    batches = [candidates(rng, 200, np.float64) for _ in range(16)]

    def run(b):
        pos, contact = b
        return v.score_batch(s0, positions=pos, entities=["wine_bottle_1", "robot0_eef"], contacts=contact, contact_pairs=[("wine_bottle_1", "wine_rack_1")])["total"]

    serial = [run(b) for b in batches]
    with concurrent.futures.ThreadPoolExecutor(4) as ex:
        parallel = list(ex.map(run, batches))
    for a, b in zip(serial, parallel):
        assert_same(a, b)


# ---- bad input: ValueError naming the argument, never a crash ----


def test_bad_shapes_and_dtypes_raise_value_error(v):
    s0 = v.state(s0_frame())
    e = len(v.entities)
    ok = np.zeros((4, e, 3))
    cases = [
        (dict(positions=np.zeros((4, e))), "positions"),
        (dict(positions=np.zeros((4, e + 1, 3))), "positions"),
        (dict(positions=np.zeros((4, e, 3), dtype=np.int64)), "positions"),
        (dict(positions=np.zeros((4, e, 3), dtype=np.complex128)), "positions"),
        (dict(positions=np.zeros((4, e, 6))[:, :, ::2]), "positions"),
        (dict(positions=ok.tolist()), "positions"),
        (dict(positions=ok, orientations=np.zeros((4, e, 3))), "orientations"),
        (dict(positions=ok, orientations=np.zeros((5, e, 3, 3))), "orientations"),
        (dict(joints=np.zeros((4, len(v.joints) + 2))), "joints"),
        (dict(contacts=np.zeros((4, 1))), "contact_pairs"),
        (dict(contacts=np.zeros((4, 2)), contact_pairs=[("wine_bottle_1", "wine_rack_1")]), "contacts"),
        (dict(contacts=np.zeros((4, 1), dtype=np.int32), contact_pairs=[("wine_bottle_1", "wine_rack_1")]), "contacts"),
        (dict(positions=np.zeros((4, 1, 3)), entities=["no_such_thing"]), "entities"),
        (dict(), "at least one"),
    ]
    for kwargs, name in cases:
        with pytest.raises(ValueError, match=name):
            v.score_batch(s0, **kwargs)
    with pytest.raises(ValueError, match="events"):
        v.score([0.0] * (len(v.schema) - 1))
    with pytest.raises(ValueError, match="events"):
        v.score_events(np.zeros((3, len(v.schema) + 1)))
    with pytest.raises(ValueError, match="events"):
        v.score_events(np.zeros(len(v.schema)))
    with pytest.raises(ValueError, match="events"):
        v.score_events(np.zeros((3, len(v.schema)), dtype=np.int8))
    with pytest.raises(ValueError, match="frame"):
        v.state({"t": "yesterday"})
    with pytest.raises(ValueError, match="frame"):
        v.state({"poses": {"plate_1": {"pos": [float("nan"), 0, 0]}}})
    with pytest.raises(ValueError, match="profile"):
        evwm.compile(WINE_RACK).verifier(profile="nope")
    with pytest.raises(ValueError, match="scene"):
        evwm.compile(WINE_RACK).verifier(scene={"entities": {"x": {"kind": "spaceship"}}})
    with pytest.raises(TypeError):
        v.labels(s0, "not a state")


def test_a_state_of_another_layout_is_refused(v, shared):
    other = evwm.compile(LIBERO_GOAL / "turn_on_the_stove.bddl").verifier()
    st = other.state({})
    with pytest.raises(ValueError, match="s0"):
        v.labels(st, st)
    # A verifier of the same spec and scene shares the layout.
    v2 = evwm.compile(WINE_RACK).verifier(scene={"entities": {"robot0_eef": {"kind": "agent"}}})
    s = v2.state(s0_frame())
    assert v.labels(s, s).shape == (len(v.schema),)


def test_torch_style_dlpack_and_state_accessors(v):
    s0 = v.state(s0_frame([("wine_bottle_1", "wine_rack_1")]))
    assert s0.positions.shape == (len(v.entities), 3)
    assert s0.orientations.shape == (len(v.entities), 3, 3)
    assert list(s0.position("wine_bottle_1")) == POSES["wine_bottle_1"]
    assert s0.contacts == [("wine_bottle_1", "wine_rack_1")] or s0.contacts == [("wine_rack_1", "wine_bottle_1")]
    assert v.eef == "robot0_eef" and v.profile == "libero"

    class Tensor:  # what torch.Tensor offers: __dlpack__ and __dlpack_device__
        def __init__(self, a):
            self.a = a

        def __dlpack__(self, **kw):
            return self.a.__dlpack__(**kw)

        def __dlpack_device__(self):
            return self.a.__dlpack_device__()

    pos = np.array([[[-0.2, -0.05, 0.91]]])
    a = v.score_batch(s0, positions=Tensor(pos), entities=["wine_bottle_1"])
    b = v.score_batch(s0, positions=pos, entities=["wine_bottle_1"])
    assert_same(a["total"], b["total"])


def test_repeated_calls_restore_what_the_last_call_wrote(v):
    """Buffers are reused between calls of the same size and base: whatever one call wrote
    (positions, orientations, contacts) must not leak into the next."""
    rng = np.random.default_rng(5)
    pair = [("wine_bottle_1", "wine_rack_1")]
    s0 = v.state(s0_frame())
    n = 50
    pos, contact = candidates(rng, n, np.float64)
    both = ["wine_bottle_1", "robot0_eef"]
    v.score_batch(s0, positions=pos, entities=both, contacts=contact, contact_pairs=pair)
    # Only the end-effector now, no contact: the bottle is back at s0 and out of contact.
    eef = pos[:, 1:2].copy()
    got = v.score_batch(s0, positions=eef, entities=["robot0_eef"], contacts=np.zeros((n, 1), bool), contact_pairs=pair, events=True)
    frames = []
    for i in range(n):
        f = s0_frame([])
        f["poses"]["robot0_eef"] = {"pos": eef[i, 0].tolist()}
        frames.append(f)
    want, events = loop_scores(v, s0, frames)
    assert_same(got["events"], events)
    # An orientation, then a call without one: the orientation is s0's again.
    q = rng.normal(size=(n, 1, 4))
    v.score_batch(s0, orientations=q, entities=["wine_bottle_1"])
    got = v.score_batch(s0, positions=eef, entities=["robot0_eef"], events=True)
    frames = []
    for i in range(n):
        f = s0_frame([])
        f["poses"]["robot0_eef"] = {"pos": eef[i, 0].tolist()}
        frames.append(f)
    want, events = loop_scores(v, s0, frames)
    assert_same(got["events"], events)


def test_goal_batch_is_the_success_channel(v):
    rng = np.random.default_rng(9)
    s0 = v.state(s0_frame())
    pos, contact = candidates(rng, 500, np.float64)
    kw = dict(entities=["wine_bottle_1", "robot0_eef"], contacts=contact, contact_pairs=[("wine_bottle_1", "wine_rack_1")])
    g = v.goal_batch(s0, positions=pos, **kw)
    ev = v.score_batch(s0, positions=pos, events=True, **kw)["events"]
    assert_same(g["value"], ev[:, v.index("success")])
    assert_same(g["margin"], ev[:, v.index("margin(goal)")])
    assert 0 < (g["value"] == 1).sum() < 500


def test_zero_candidates(v):
    s0 = v.state(s0_frame())
    got = v.score_batch(s0, positions=np.zeros((0, 1, 3)), entities=["wine_bottle_1"], events=True)
    assert got["total"].shape == (0,) and got["events"].shape == (0, len(v.schema))
    assert v.score_events(np.zeros((0, len(v.schema))))["total"].shape == (0,)
