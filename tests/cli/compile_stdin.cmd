compile -
stdin: tests/data/compile/ok/behavior_quantifiers.bddl
