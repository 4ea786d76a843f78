compile --emit json tests/data/compile/ok/libero_minimal.bddl
