compile --emit dot tests/data/compile/ok/derived_predicate.bddl --domain tests/data/compile/domains/stacking.bddl
