compile --emit none --domain tests/data/compile/domains/stacking.bddl tests/data/compile/ok
