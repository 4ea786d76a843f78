dataset --episodes 2000000 -o $TMP/evwm-cli-dataset-big
