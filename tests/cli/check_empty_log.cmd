check -q tests/data/check/drawer_constraints.bddl tests/data/check/empty.mcap
