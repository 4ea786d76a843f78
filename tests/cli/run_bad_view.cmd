run specs/navigation/wall_single.bddl --view front -q --out /tmp/evwm-cli-bad-view.mcap
