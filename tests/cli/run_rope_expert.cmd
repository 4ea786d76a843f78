run specs/rope/push_rope.bddl --seed 1 --steps 20 --out $TMP/evwm-cli-run-rope.mcap
