run specs/navigation/wall_single.bddl --view front -q --out $TMP/evwm-cli-bad-view.mcap
