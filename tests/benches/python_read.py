#!/usr/bin/env python3
"""The Python baseline for the check benchmark: read an evwm MCAP log with the `mcap` package
(`pip install mcap zstandard`) and `json.loads` every message, nothing else.

    python3 tests/benches/python_read.py target/tmp/evwm-check-bench-100000.mcap
"""

import json
import sys
import time

from mcap.reader import make_reader


def main(path):
    start = time.perf_counter()
    n = 0
    with open(path, "rb") as f:
        for _schema, _channel, message in make_reader(f).iter_messages():
            json.loads(message.data)
            n += 1
    secs = time.perf_counter() - start
    print(f"{path}: {n} messages in {secs:.2f} s: {n / secs:.0f} messages/s")


if __name__ == "__main__":
    main(sys.argv[1])
