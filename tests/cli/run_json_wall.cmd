run specs/navigation/wall_single.bddl --seed 2 --steps 30 --format json -o /tmp/evwm-cli-run-json.mcap
