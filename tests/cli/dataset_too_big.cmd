dataset --episodes 2000000 -o /tmp/evwm-cli-dataset-big
