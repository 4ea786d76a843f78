compile tests/data/compile/ok/libero_minimal.bddl tests/data/compile/err/open_a_plate.bddl tests/data/compile/ok/two_goal_formulas.bddl
