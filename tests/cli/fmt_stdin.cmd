fmt -
stdin: tests/cli/unformatted.bddl
