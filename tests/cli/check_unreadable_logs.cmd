check -q tests/data/check/drawer_constraints.bddl tests/data/check/drawer_truncated.mcap tests/data/check/drawer_bad_frame.jsonl no/such/log.mcap
