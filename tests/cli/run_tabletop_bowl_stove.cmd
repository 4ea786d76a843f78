run specs/libero_goal/put_the_bowl_on_the_stove.bddl --seed 4 -q --out $TMP/evwm-cli-run-bowl-stove.mcap
