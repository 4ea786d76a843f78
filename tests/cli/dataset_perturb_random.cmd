dataset specs/libero_goal/put_the_bowl_on_the_plate.bddl --policy random --perturb 0.1 -o $TMP/d
