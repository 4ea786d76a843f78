compile --format program --profile strict specs/libero_goal/turn_on_the_stove.bddl
