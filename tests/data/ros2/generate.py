#!/usr/bin/env python3
"""A ROS 2 bag (MCAP, `ros2` profile, CDR) written by an independent encoder, for evwm's ROS 2
reader tests.

It replays the first 12 frames of the LIBERO fixture episode
`open_the_top_drawer_and_put_the_bowl_inside/episode_07_teleport.jsonl` as a robot would publish
them, with `mcap-ros2-support` (`pip install mcap-ros2-support`, tested with 0.6.0):

- `/tf_static` (once, t = 0): world -> table_link (the table zones' parent frame), table_link ->
  each table zone, world -> cabinet_base -> wooden_cabinet_1 (an extra link, so a chain
  composes), world -> stove_link (flat_stove_1), world -> robot_base;
- `/tf` (each frame): wooden_cabinet_1 -> top_drawer_site (the drawer's region, which moves
  with the drawer) and robot_base -> bowl_link (the bowl, through the robot's base);
- `/joint_states` (each frame, after /tf): the cabinet and stove joints under ROS names.

`drawer.scene.json` maps tf frame ids and joint names to the spec's entities and gives the
scene (kinds, site sizes, joints); `drawer_shapes.scene.json` adds shapes for
`--contacts-from-geometry`. `expected.json` holds, for each /joint_states message, the
world pose of every mapped entity (composed here, in plain Python) and the joint positions, so
the Rust reader's CDR decoding and tf composition are checked against independent values.

Run from the repository root (deterministic):
    python3 tests/data/ros2/generate.py
"""

import json
import math
import os

from mcap_ros2.writer import Writer

HERE = os.path.dirname(os.path.abspath(__file__))
FIXTURE = os.path.join(
    HERE, "../../../../shared/fixtures/libero-logs/open_the_top_drawer_and_put_the_bowl_inside/"
    "episode_07_teleport.jsonl")
FRAMES = 12
BASE_NS = 1_700_000_000_000_000_000

TIME = "int32 sec\nuint32 nanosec\n"
HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
SEP = "=" * 80 + "\n"
TF_MSGDEF = (
    "geometry_msgs/TransformStamped[] transforms\n" + SEP
    + "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n"
    "geometry_msgs/Transform transform\n" + SEP
    + "MSG: std_msgs/Header\n" + HEADER + SEP
    + "MSG: builtin_interfaces/Time\n" + TIME + SEP
    + "MSG: geometry_msgs/Transform\ngeometry_msgs/Vector3 translation\n"
    "geometry_msgs/Quaternion rotation\n" + SEP
    + "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n" + SEP
    + "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n")
JS_MSGDEF = (
    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
    "float64[] effort\n" + SEP
    + "MSG: std_msgs/Header\n" + HEADER + SEP
    + "MSG: builtin_interfaces/Time\n" + TIME)

ZONES = ["main_table_cabinet_region", "main_table_stove_region"]
JOINTS = {
    "wooden_cabinet_1_top_level": "cabinet_top_drawer_joint",
    "wooden_cabinet_1_middle_level": "cabinet_middle_drawer_joint",
    "wooden_cabinet_1_bottom_level": "cabinet_bottom_drawer_joint",
    "flat_stove_1_button": "stove_knob_joint",
}


# Quaternions as (w, x, y, z); poses as (position, quaternion).
def qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def qnorm(q):
    n = math.sqrt(sum(c * c for c in q))
    return tuple(c / n for c in q)


def qconj(q):
    return (q[0], -q[1], -q[2], -q[3])


def rotate(q, v):
    w, x, y, z = qmul(qmul(q, (0.0, *v)), qconj(q))
    return (x, y, z)


def compose(a, b):
    """a * b: b expressed in a's frame, composed into a's parent."""
    pa, qa = a
    pb, qb = b
    r = rotate(qa, pb)
    return ((pa[0] + r[0], pa[1] + r[1], pa[2] + r[2]), qmul(qa, qb))


def inverse(a):
    p, q = a
    qi = qconj(q)
    r = rotate(qi, p)
    return ((-r[0], -r[1], -r[2]), qi)


def matrix_to_quat(m):
    """Row-major 3x3 rotation matrix to a unit quaternion (w, x, y, z)."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    tr = m00 + m11 + m22
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 > m11 and m00 > m22:
        s = math.sqrt(1.0 + m00 - m11 - m22) * 2
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 > m22:
        s = math.sqrt(1.0 + m11 - m00 - m22) * 2
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = math.sqrt(1.0 + m22 - m00 - m11) * 2
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    return qnorm(q)


def pose_of(p):
    q = matrix_to_quat(p["rot"]) if "rot" in p else qnorm(tuple(p["quat_wxyz"]))
    return (tuple(p["pos"]), q)


def transform(stamp_ns, parent, child, pose):
    (x, y, z), (qw, qx, qy, qz) = pose
    return {
        "header": {"stamp": {"sec": stamp_ns // 10**9, "nanosec": stamp_ns % 10**9},
                   "frame_id": parent},
        "child_frame_id": child,
        "transform": {"translation": {"x": x, "y": y, "z": z},
                      "rotation": {"x": qx, "y": qy, "z": qz, "w": qw}},
    }


def main():
    lines = open(FIXTURE).read().splitlines()
    scene = json.loads(lines[0])
    frames = [json.loads(l) for l in lines[1:1 + FRAMES]]
    keep = ["akita_black_bowl_1", "wooden_cabinet_1", "flat_stove_1", "main_table",
            "wooden_cabinet_1_top_region"] + ZONES
    scene["entities"] = {k: v for k, v in scene["entities"].items() if k in keep}
    scene["source"] = "tests/data/ros2/generate.py (mcap-ros2-support)"
    first = frames[0]["poses"]
    table = ((0.0, 0.0, 0.8), qnorm((0.9, 0.0, 0.0, 0.1)))
    cabinet_base = ((0.03, -0.2, 0.0), qnorm((0.95, 0.0, 0.0, -0.3)))
    robot_base = ((-0.6, 0.0, 0.9), qnorm((0.8, 0.1, -0.05, 0.3)))
    cabinet = pose_of(first["wooden_cabinet_1"])
    static = [("world", "table_link", table), ("world", "cabinet_base", cabinet_base),
              ("cabinet_base", "wooden_cabinet_1", compose(inverse(cabinet_base), cabinet)),
              ("world", "stove_link", pose_of(first["flat_stove_1"])),
              ("world", "robot_base", robot_base)]
    for z in ZONES:
        static.append(("table_link", z + "_frame", compose(inverse(table), pose_of(first[z]))))

    def world_pose(frame, tf):
        out = {}
        for parent, child, pose in tf:
            out[child] = pose if parent == "world" else compose(out[parent], pose)
        return out

    expected = []
    path = os.path.join(HERE, "drawer.mcap")
    with open(path, "wb") as f:
        w = Writer(f)
        tf_schema = w.register_msgdef("tf2_msgs/msg/TFMessage", TF_MSGDEF)
        js_schema = w.register_msgdef("sensor_msgs/msg/JointState", JS_MSGDEF)
        w.write_message("/tf_static", tf_schema,
                        {"transforms": [transform(BASE_NS, p, c, x) for p, c, x in static]},
                        log_time=BASE_NS, publish_time=BASE_NS)
        for i, fr in enumerate(frames):
            ns = BASE_NS + round(fr["t"] * 1e9)
            poses = fr["poses"]
            drawer = compose(inverse(cabinet), pose_of(poses["wooden_cabinet_1_top_region"]))
            bowl = compose(inverse(robot_base), pose_of(poses["akita_black_bowl_1"]))
            dynamic = [("wooden_cabinet_1", "top_drawer_site", drawer),
                       ("robot_base", "bowl_link", bowl)]
            w.write_message("/tf", tf_schema,
                            {"transforms": [transform(ns, p, c, x) for p, c, x in dynamic]},
                            log_time=ns, publish_time=ns, sequence=i)
            names = list(JOINTS.values())
            positions = [fr["joints"][k] for k in JOINTS]
            w.write_message("/joint_states", js_schema, {
                "header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": ""},
                "name": names, "position": positions, "velocity": [], "effort": []},
                log_time=ns, publish_time=ns, sequence=i)
            wp = world_pose(fr, static + dynamic)
            ent = {"akita_black_bowl_1": wp["bowl_link"], "wooden_cabinet_1": wp["wooden_cabinet_1"],
                   "flat_stove_1": wp["stove_link"], "wooden_cabinet_1_top_region": wp["top_drawer_site"]}
            for z in ZONES:
                ent[z] = wp[z + "_frame"]
            expected.append({
                "t": (ns - BASE_NS) / 1e9,
                "poses": {k: {"pos": list(p), "quat_wxyz": list(q)} for k, (p, q) in ent.items()},
                "joints": {k: fr["joints"][k] for k in JOINTS},
            })
        w.finish()
    ros_scene = {
        "world_frame": "world",
        "frames": {"akita_black_bowl_1": "bowl_link", "wooden_cabinet_1": "wooden_cabinet_1",
                   "flat_stove_1": "stove_link", "wooden_cabinet_1_top_region": "top_drawer_site",
                   **{z: z + "_frame" for z in ZONES}},
        "joints": JOINTS,
        "scene": scene,
    }
    with open(os.path.join(HERE, "drawer.scene.json"), "w") as f:
        json.dump(ros_scene, f, indent=1)
        f.write("\n")
    # The same with shapes, for --contacts-from-geometry: the bowl as a 4 cm ball, the drawer
    # region as its site box, the stove as a slab.
    ros_scene["shapes"] = {
        "akita_black_bowl_1": {"sphere": 0.04},
        "wooden_cabinet_1_top_region": {"box": [0.02993, 0.07561, 0.10224]},
        "flat_stove_1": {"box": [0.1, 0.1, 0.02]},
    }
    ros_scene["contact_tolerance"] = 0.005
    with open(os.path.join(HERE, "drawer_shapes.scene.json"), "w") as f:
        json.dump(ros_scene, f, indent=1)
        f.write("\n")
    with open(os.path.join(HERE, "expected.json"), "w") as f:
        json.dump({"clock": "/joint_states", "frames": expected}, f, indent=None)
        f.write("\n")


if __name__ == "__main__":
    main()
