run specs/libero_goal/put_the_bowl_on_the_plate.bddl --seed 3 -q --out $TMP/evwm-cli-run-bowl-plate.mcap
