run specs/navigation/pointmaze_umaze.bddl --goal region --out $TMP/pm.mcap
