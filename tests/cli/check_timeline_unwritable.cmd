check --timeline /no/such/dir/t.svg tests/data/check/drawer_constraints.bddl tests/data/check/drawer_3_frames.jsonl -q
