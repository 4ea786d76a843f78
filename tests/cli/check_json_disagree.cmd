check --format json --compare-labels tests/data/check/drawer_constraints.bddl tests/data/check/drawer_wrong_labels.jsonl
