run specs/navigation/pointmaze_umaze.bddl --goal random-state --seed 3 --out /tmp/evwm-cli-run-pointmaze.mcap
