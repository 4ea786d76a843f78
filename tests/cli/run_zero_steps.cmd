run --steps 0 --out $TMP/evwm-cli-run-zero.mcap
