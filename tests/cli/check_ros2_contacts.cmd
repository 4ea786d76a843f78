check --ros2-scene tests/data/ros2/drawer_shapes.scene.json --contacts-from-geometry --rate 4 tests/data/check/drawer_constraints.bddl tests/data/ros2/drawer.mcap
