run specs/libero_goal/put_the_bowl_on_top_of_the_cabinet.bddl --seed 5 -q --out $TMP/evwm-cli-run-bowl-cabinet.mcap
