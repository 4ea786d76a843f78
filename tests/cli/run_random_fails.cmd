run specs/navigation/pointmaze_umaze.bddl --policy random --seed 1 -q --out $TMP/evwm-cli-run-random.mcap
