check --ros2-scene tests/data/ros2/drawer.scene.json --clock /joint_states -q tests/data/check/drawer_constraints.bddl tests/data/ros2/drawer.mcap
