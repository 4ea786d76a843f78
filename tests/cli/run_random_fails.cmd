run --policy random --seed 1 -q --out /tmp/evwm-cli-run-random.mcap
