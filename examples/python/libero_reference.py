"""LIBERO's own check_success path for (On obj site), without MuJoCo.

The functions and methods below are copied from LIBERO 0.1.1 (MIT licence;
libero/libero/envs/bddl_base_domain.py ``get_object``, problems/libero_tabletop_manipulation.py
``_check_success``/``_eval_predicate``, predicates ``On`` and ``eval_predicate_fn``,
object_states/base_object_states.py ``SiteObjectState.check_ontop``, objects/site_object.py
``SiteObject.under``) and robosuite 1.4 (``MujocoEnv.check_contact``), with their bodies as
released. Only MuJoCo is replaced: ``Sim`` holds ``data.body_xpos``, the site frames and the
contact list that MuJoCo would, so the Python that runs per state is LIBERO's.
"""

import numpy as np


# ---- stand-ins for MuJoCo's sim ----------------------------------------------------------------


class Contact:
    __slots__ = ("geom1", "geom2")

    def __init__(self, g1, g2):
        self.geom1, self.geom2 = g1, g2


class Model:
    def __init__(self, geom_names):
        self._names = list(geom_names)

    def geom_id2name(self, i):
        return self._names[i]


class Data:
    def __init__(self, body_xpos, sites):
        self.body_xpos = body_xpos
        self._sites = sites  # name -> (pos, mat)
        self.contact = []
        self.ncon = 0

    def get_site_xpos(self, name):
        return self._sites[name][0]

    def get_site_xmat(self, name):
        return self._sites[name][1]


class Sim:
    def __init__(self, model, data):
        self.model, self.data = model, data


class MujocoObject:
    def __init__(self, name, contact_geoms):
        self.name = name
        self.contact_geoms = contact_geoms


# ---- LIBERO 0.1.1 ------------------------------------------------------------------------------


class SiteObject:
    def __init__(self, name, parent_name, size):
        self.name = name
        self.parent_name = parent_name
        self.size = np.array(size)

    def under(self, this_position, this_mat, other_position, other_height=0.10):
        total_size = self.size  # np.abs(this_mat @ self.size)

        delta_position = this_mat @ (other_position - this_position)
        return total_size[2] - 0.005 < delta_position[2] < total_size[
            2
        ] + other_height and np.all(np.abs(delta_position[:2]) < total_size[:2])


class ObjectState:
    def __init__(self, env, object_name):
        self.env = env
        self.object_name = object_name


class SiteObjectState:
    def __init__(self, env, object_name, parent_name):
        self.env = env
        self.object_name = object_name
        self.parent_name = parent_name

    def check_ontop(self, other):
        this_object = self.env.object_sites_dict[self.object_name]
        if hasattr(this_object, "under"):
            this_object_position = self.env.sim.data.get_site_xpos(self.object_name)
            this_object_mat = self.env.sim.data.get_site_xmat(self.object_name)
            other_object = self.env.get_object(other.object_name)
            other_object_position = self.env.sim.data.body_xpos[
                self.env.obj_body_id[other.object_name]
            ]
            parent_object = self.env.get_object(self.parent_name)
            if parent_object is None:
                return this_object.under(
                    this_object_position, this_object_mat, other_object_position
                )
            else:
                return this_object.under(
                    this_object_position, this_object_mat, other_object_position
                ) and self.env.check_contact(parent_object, other_object)
        else:
            return True


class BinaryAtomic:
    pass


class On(BinaryAtomic):
    def __call__(self, arg1, arg2):
        return arg2.check_ontop(arg1)


VALIDATE_PREDICATE_FN_DICT = {"on": On()}


def eval_predicate_fn(predicate_fn_name, *args):
    assert predicate_fn_name in VALIDATE_PREDICATE_FN_DICT
    return VALIDATE_PREDICATE_FN_DICT[predicate_fn_name](*args)


class Env:
    """The parts of LIBERO's problem class that check_success reads."""

    def __init__(self, sim, fixtures, objects, sites, obj_body_id, goal_state):
        self.sim = sim
        self.fixtures_dict = fixtures
        self.objects_dict = objects
        self.object_sites_dict = sites
        self.obj_body_id = obj_body_id
        self.parsed_problem = {"goal_state": goal_state}
        self.object_states_dict = {}

    # bddl_base_domain.py
    def get_object(self, object_name):
        for query_dict in [
            self.fixtures_dict,
            self.objects_dict,
            self.object_sites_dict,
        ]:
            if object_name in query_dict:
                return query_dict[object_name]

    # robosuite 1.4, MujocoEnv.check_contact
    def check_contact(self, geoms_1, geoms_2=None):
        if type(geoms_1) is str:
            geoms_1 = [geoms_1]
        elif isinstance(geoms_1, MujocoObject):
            geoms_1 = geoms_1.contact_geoms
        if type(geoms_2) is str:
            geoms_2 = [geoms_2]
        elif isinstance(geoms_2, MujocoObject):
            geoms_2 = geoms_2.contact_geoms
        for d in self.sim.data.contact[: self.sim.data.ncon]:
            # check contact geom in geoms
            c1_in_g1 = self.sim.model.geom_id2name(d.geom1) in geoms_1
            c2_in_g2 = self.sim.model.geom_id2name(d.geom2) in geoms_2 if geoms_2 is not None else True
            # check contact geom in geoms (flipped)
            c2_in_g1 = self.sim.model.geom_id2name(d.geom2) in geoms_1
            c1_in_g2 = self.sim.model.geom_id2name(d.geom1) in geoms_2 if geoms_2 is not None else True
            if (c1_in_g1 and c2_in_g2) or (c1_in_g2 and c2_in_g1):
                return True
        return False

    # problems/libero_tabletop_manipulation.py
    def _check_success(self):
        goal_state = self.parsed_problem["goal_state"]
        result = True
        for state in goal_state:
            result = self._eval_predicate(state) and result
        return result

    def _eval_predicate(self, state):
        if len(state) == 3:
            # Checking binary logical predicates
            predicate_fn_name = state[0]
            object_1_name = state[1]
            object_2_name = state[2]
            return eval_predicate_fn(
                predicate_fn_name,
                self.object_states_dict[object_1_name],
                self.object_states_dict[object_2_name],
            )
        elif len(state) == 2:
            # Checking unary logical predicates
            predicate_fn_name = state[0]
            object_name = state[1]
            return eval_predicate_fn(predicate_fn_name, self.object_states_dict[object_name])


# ---- the wine-rack scene ----------------------------------------------------------------------


OBJECTS = ["wine_bottle_1", "akita_black_bowl_1", "plate_1", "cream_cheese_1"]
FIXTURES = ["main_table", "wooden_cabinet_1", "flat_stove_1", "wine_rack_1"]
# Two collision geoms per body; MuJoCo reports two contact points per resting pair.
GEOMS = {name: [f"{name}_g{k}" for k in range(2)] for name in OBJECTS + FIXTURES}
RESTING = ["akita_black_bowl_1", "plate_1", "cream_cheese_1", "wooden_cabinet_1", "flat_stove_1", "wine_rack_1"]


def wine_rack_env(site_pos, site_rot, site_half):
    """An Env for (On wine_bottle_1 wine_rack_1_top_region) with a body table and site frame."""
    names = [g for n in OBJECTS + FIXTURES for g in GEOMS[n]]
    gid = {g: i for i, g in enumerate(names)}
    sites = {"wine_rack_1_top_region": (np.array(site_pos), np.array(site_rot).reshape(3, 3))}
    data = Data(np.zeros((len(OBJECTS) + len(FIXTURES), 3)), sites)
    env = Env(
        Sim(Model(names), data),
        fixtures={n: MujocoObject(n, GEOMS[n]) for n in FIXTURES},
        objects={n: MujocoObject(n, GEOMS[n]) for n in OBJECTS},
        sites={"wine_rack_1_top_region": SiteObject("wine_rack_1_top_region", "wine_rack_1", site_half)},
        obj_body_id={n: i for i, n in enumerate(OBJECTS + FIXTURES)},
        goal_state=[["on", "wine_bottle_1", "wine_rack_1_top_region"]],
    )
    env.object_states_dict = {
        "wine_bottle_1": ObjectState(env, "wine_bottle_1"),
        "wine_rack_1_top_region": SiteObjectState(env, "wine_rack_1_top_region", "wine_rack_1"),
    }
    # Every resting body touches the table; the bottle touches the table or (per candidate) the rack.
    table = GEOMS["main_table"][0]
    resting = [Contact(gid[GEOMS[n][k]], gid[table]) for n in RESTING for k in range(2)]

    def contacts(bottle_on_rack):
        other = GEOMS["wine_rack_1"][0] if bottle_on_rack else table
        return resting + [Contact(gid[GEOMS["wine_bottle_1"][k]], gid[other]) for k in range(2)]

    return env, contacts
