compile --emit program specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl
