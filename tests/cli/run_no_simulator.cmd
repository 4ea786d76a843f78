run tests/data/sim/no_fixture.bddl --out $TMP/evwm-cli-run-nofixture.mcap
