check --explain 99 tests/data/check/drawer_constraints.bddl tests/data/check/drawer_3_frames.jsonl
