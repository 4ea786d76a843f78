check --compare-labels --explain 1 $SHARED/corpus/behavior/bringing_water/problem0.bddl tests/data/check/bringing_water_facts.jsonl
