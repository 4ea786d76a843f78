compile tests/data/cli/named_dir.bddl tests/data/compile/ok/libero_minimal.bddl
