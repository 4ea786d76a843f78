run --noise nan --out /tmp/evwm-cli-run-nan.mcap
