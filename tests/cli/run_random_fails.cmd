run specs/navigation/pointmaze_umaze.bddl --policy random --seed 1 -q --out /tmp/evwm-cli-run-random.mcap
