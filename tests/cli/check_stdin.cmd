check -q --compare-labels tests/data/check/drawer_constraints.bddl -
stdin: tests/data/check/drawer_wrong_labels.jsonl
