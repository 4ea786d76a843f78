run $SHARED/corpus/libero/libero_90/KITCHEN_SCENE6_close_the_microwave.bddl --out $TMP/evwm-cli-run-microwave.mcap
