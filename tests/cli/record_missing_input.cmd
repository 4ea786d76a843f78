record -o target/evwm-record-never-written.mcap no/such/input.jsonl
