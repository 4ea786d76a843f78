run --noise nan --out $TMP/evwm-cli-run-nan.mcap
