"""evwm: compile BDDL robot task specs into verifiers, in-process.

    import evwm, numpy as np
    spec = evwm.compile("specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl")
    v = spec.verifier(profile="libero", scene={"entities": {"robot0_eef": {"kind": "agent"}}})
    s0 = v.state(first_frame_dict)
    scores = v.score_batch(s0, positions=candidates, entities=["wine_bottle_1"])  # (N, 1, 3)
    report = evwm.check(spec, "episode.mcap")

The reference is docs/PYTHON.md; the types are in the stubs beside this file.
"""

from ._evwm import (
    Diagnostic,
    Episode,
    Error,
    LogError,
    Report,
    Spec,
    SpecError,
    State,
    Verifier,
    __version__,
    check,
    compile,
    read_log,
)

__all__ = [
    "Diagnostic",
    "Episode",
    "Error",
    "LogError",
    "Report",
    "Spec",
    "SpecError",
    "State",
    "Verifier",
    "__version__",
    "check",
    "compile",
    "read_log",
]
