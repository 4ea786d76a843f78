check --profile libero --compare-labels --quiet $SHARED/corpus/libero/libero_goal/put_the_wine_bottle_on_top_of_the_cabinet.bddl $SHARED/fixtures/libero-logs/put_the_wine_bottle_on_top_of_the_cabinet
