check --ros2-scene tests/data/ros2/drawer.scene.json --clock /nonexistent -q tests/data/check/drawer_constraints.bddl tests/data/ros2/drawer.mcap
