compile --emit none $SHARED/corpus/libero/libero_goal/put_the_bowl_on_the_plate.bddl $SHARED/corpus/behavior/bringing_water/problem0.bddl
