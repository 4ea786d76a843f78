fmt --check tests/data/compile/err/unclosed_paren.bddl
