compile --emit yaml specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl
