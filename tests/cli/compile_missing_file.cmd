compile no/such/file.bddl
