check --format jsonl --jobs 2 tests/data/check/drawer_constraints.bddl tests/data/check/drawer_3_frames.jsonl tests/data/check/drawer_wrong_labels.jsonl
