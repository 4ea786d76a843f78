run specs/goals/pointmaze_reach_the_left_corridor.bddl --goal region --seed 4 -q --out $TMP/pm.mcap
