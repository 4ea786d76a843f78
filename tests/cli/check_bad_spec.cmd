check tests/data/compile/err/unknown_object.bddl tests/data/check/drawer_3_frames.jsonl
