run --steps 0 --out /tmp/evwm-cli-run-zero.mcap
