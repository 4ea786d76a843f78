check --profile libero --compare-labels --quiet $SHARED/corpus/libero/libero_goal/open_the_middle_drawer_of_the_cabinet.bddl $SHARED/fixtures/libero-logs/open_the_middle_drawer_of_the_cabinet
