"""examples/python/cem_wine_rack.py runs: the CEM reaches the goal and LIBERO's own
check_success path agrees with evwm on every checked candidate."""

import subprocess
import sys

from conftest import REPO


def test_cem_example_runs_and_agrees_with_libero():
    p = subprocess.run(
        [sys.executable, str(REPO / "examples" / "python" / "cem_wine_rack.py"), "--repeat", "2"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    assert "3000/3000 candidates agree" in p.stdout
    assert "success 1.0" in p.stdout
