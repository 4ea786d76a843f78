check --ros2-scene tests/data/ros2/drawer_typo.scene.json --clock /joint_states tests/data/check/drawer_constraints.bddl tests/data/ros2/drawer.mcap
