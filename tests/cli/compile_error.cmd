compile tests/data/compile/err/unknown_object.bddl
