run specs/libero_goal/put_the_cream_cheese_in_the_bowl.bddl --seed 6 -q --out $TMP/evwm-cli-run-cheese-bowl.mcap
