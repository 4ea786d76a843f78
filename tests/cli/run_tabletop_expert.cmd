run specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl --seed 1 --out $TMP/evwm-cli-run-tabletop.mcap
