run --out /no/such/dir/run.mcap
