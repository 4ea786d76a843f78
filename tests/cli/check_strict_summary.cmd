check --profile strict -q $SHARED/corpus/libero/libero_goal/put_the_bowl_on_the_stove.bddl $SHARED/fixtures/libero-logs/put_the_bowl_on_the_stove
