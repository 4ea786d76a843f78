run tests/data/sim/no_fixture.bddl --out /tmp/evwm-cli-run-nofixture.mcap
