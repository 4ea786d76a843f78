run specs/navigation/wall_single.bddl --seed 1 --out /tmp/evwm-cli-run-wall.mcap
