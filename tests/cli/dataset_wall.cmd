dataset specs/navigation/wall_single.bddl --episodes 3 --jobs 2 --mcap -o /tmp/evwm-cli-dataset-wall
