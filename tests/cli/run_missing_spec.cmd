run tests/data/sim/missing.bddl
