run --goal random-state --steps 5 -o /tmp/evwm-cli-run-goal.mcap
