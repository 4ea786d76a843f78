dataset specs/navigation/wall_single.bddl --episodes 3 --jobs 2 --mcap -o $TMP/evwm-cli-dataset-wall
