dataset specs/rope/push_rope.bddl --episodes 2 --steps 3 --jobs 1 --mcap -o $TMP/evwm-cli-dataset-rope
