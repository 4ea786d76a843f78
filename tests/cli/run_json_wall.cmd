run specs/navigation/wall_single.bddl --seed 2 --steps 30 --format json -o $TMP/evwm-cli-run-json.mcap
