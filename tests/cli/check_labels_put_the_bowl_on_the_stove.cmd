check --profile libero --compare-labels --quiet $SHARED/corpus/libero/libero_goal/put_the_bowl_on_the_stove.bddl $SHARED/fixtures/libero-logs/put_the_bowl_on_the_stove
