run specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl --policy random -q --out $TMP/evwm-cli-run-tabletop-random.mcap
