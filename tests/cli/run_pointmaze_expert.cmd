run --goal random-state --seed 3 --out /tmp/evwm-cli-run-pointmaze.mcap
