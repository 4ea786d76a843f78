run specs/navigation/pointmaze_umaze.bddl --goal random-state --seed 3 --out $TMP/evwm-cli-run-pointmaze.mcap
