run specs/rope/push_rope.bddl --policy random --seed 1 -q --out $TMP/evwm-cli-run-rope-random.mcap
