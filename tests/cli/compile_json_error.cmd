compile --emit json tests/data/compile/err/wrong_arity.bddl
