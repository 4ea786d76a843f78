run specs/libero_goal/put_the_wine_bottle_on_top_of_the_cabinet.bddl --seed 2 -q --out $TMP/evwm-cli-run-cabinet-top.mcap
