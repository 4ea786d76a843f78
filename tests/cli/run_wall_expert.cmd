run specs/navigation/wall_single.bddl --seed 1 --out $TMP/evwm-cli-run-wall.mcap
