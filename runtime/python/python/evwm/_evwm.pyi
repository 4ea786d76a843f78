"""Type stubs for evwm's extension module (re-exported by ``evwm``)."""

import os
from typing import Any, Dict, List, Literal, Optional, Sequence, Tuple, TypedDict, Union

import numpy as np
import numpy.typing as npt

__version__: str

Profile = Literal["libero", "strict"]
SpecSource = Union[str, bytes, "os.PathLike[str]"]
FloatArray = npt.NDArray[Union[np.float32, np.float64]]
F64 = npt.NDArray[np.float64]

class Error(Exception):
    """The base of evwm's own exceptions."""

class SpecError(Error):
    """A spec or domain does not compile; ``str(e)`` is every diagnostic rendered."""

    diagnostics: List["Diagnostic"]

class LogError(Error):
    """A log could not be read whole."""

    path: str
    offset: int
    """The byte offset where reading broke."""
    frames_read: int
    message: str
    report: Optional["Report"]
    """From ``check``: the report of the frames read before the break."""
    episode: Optional["Episode"]
    """From ``read_log``: what was read before the break."""

class Diagnostic:
    """One compiler diagnostic. Lines and columns are 1-based; offsets are bytes."""

    code: str
    severity: Literal["error", "warning", "note"]
    message: str
    file: str
    line: int
    column: int
    end_line: int
    end_column: int
    offset: int
    end_offset: int
    label: str
    help: Optional[str]
    notes: List[str]
    rendered: str

class Spec:
    """A compiled task spec."""

    @property
    def name(self) -> str: ...
    @property
    def domain(self) -> str: ...
    @property
    def language(self) -> Optional[str]: ...
    @property
    def origin(self) -> str: ...
    @property
    def text(self) -> str: ...
    @property
    def warnings(self) -> List[Diagnostic]: ...
    @property
    def atoms(self) -> List[str]:
        """Canonical text of every ground atom, e.g. ``"(on wine_bottle_1 plate_1)"``."""
    @property
    def entities(self) -> List[str]: ...
    @property
    def goal(self) -> str: ...
    def summary(self) -> str: ...
    def to_json(self) -> Dict[str, Any]:
        """The ``evwm.graph/1`` document."""
    def verifier(
        self, profile: Profile = "libero", scene: Union[None, str, Dict[str, Any]] = None
    ) -> "Verifier":
        """The compiled verifier, optionally for an ``evwm.scene/1`` scene (dict or JSON)."""

class State:
    """One world state in a verifier's layout (immutable)."""

    @property
    def t(self) -> float: ...
    @property
    def positions(self) -> F64:
        """``(E, 3)``, NaN where unknown."""
    @property
    def orientations(self) -> F64:
        """``(E, 3, 3)`` row-major, NaN where unknown."""
    @property
    def joints(self) -> F64:
        """``(J,)``, NaN where unknown."""
    @property
    def contacts(self) -> Optional[List[Tuple[str, str]]]: ...
    def position(self, name: str) -> Optional[F64]: ...

class Scores(TypedDict, total=False):
    total: F64
    task: F64
    semantic: F64
    physical: F64
    uncertainty: F64
    events: F64
    """``(N, C)``, only with ``events=True``."""

class Score(TypedDict):
    total: float
    task: float
    semantic: float
    physical: float
    uncertainty: float

class Verifier:
    """Event schema, labeler, score terms and batched scoring. Thread-safe."""

    @property
    def schema(self) -> List[str]:
        """Channel names, in event-vector order (``C`` of them)."""
    @property
    def groups(self) -> List[Literal["b", "r", "q", "s", "u"]]: ...
    @property
    def entities(self) -> List[str]:
        """Entity names in slot order (``E``)."""
    @property
    def joints(self) -> List[str]:
        """Joint names in slot order (``J``)."""
    @property
    def profile(self) -> Profile: ...
    @property
    def eef(self) -> Optional[str]: ...
    @property
    def weights(self) -> Dict[str, float]: ...
    def index(self, name: str) -> int: ...
    def program(self) -> str: ...
    def state(self, frame: Union[str, Dict[str, Any]]) -> State:
        """An ``evwm.frame/1`` record (dict or JSON text) as a state."""
    def labels(self, s0: State, st: State) -> F64:
        """The labeler g_task(s0, st): ``(C,)`` float64."""
    def score(self, events: Union[Sequence[float], FloatArray]) -> Score: ...
    def score_events(self, events: FloatArray) -> Scores:
        """Score ``(N, C)`` predicted event vectors."""
    def score_batch(
        self,
        s0: State,
        positions: Optional[FloatArray] = None,
        orientations: Optional[FloatArray] = None,
        joints: Optional[FloatArray] = None,
        contacts: Optional[npt.NDArray[Any]] = None,
        *,
        base: Optional[State] = None,
        entities: Optional[Sequence[str]] = None,
        joint_names: Optional[Sequence[str]] = None,
        contact_pairs: Optional[Sequence[Tuple[str, str]]] = None,
        events: bool = False,
    ) -> Scores:
        """Label and score N candidates (``base`` with the arrays written over it).

        positions ``(N, K, 3)``, orientations ``(N, K, 3, 3)`` or ``(N, K, 4)`` (w, x, y, z),
        joints ``(N, J)``, contacts ``(N, P)`` with ``contact_pairs``; ``K = len(entities)``.
        """
    def goal_batch(
        self,
        s0: State,
        positions: Optional[FloatArray] = None,
        orientations: Optional[FloatArray] = None,
        joints: Optional[FloatArray] = None,
        contacts: Optional[npt.NDArray[Any]] = None,
        *,
        base: Optional[State] = None,
        entities: Optional[Sequence[str]] = None,
        joint_names: Optional[Sequence[str]] = None,
        contact_pairs: Optional[Sequence[Tuple[str, str]]] = None,
    ) -> "Goal":
        """The goal alone (the compiled program) on N candidates; arguments as score_batch."""

class Goal(TypedDict):
    value: F64
    """1.0 true, 0.0 false, 0.5 unknown."""
    margin: F64
    """NaN where unknown."""

class Report:
    """What ``check`` found in one log, with per-frame data."""

    @property
    def log(self) -> str: ...
    @property
    def format(self) -> Optional[str]: ...
    @property
    def outcome(self) -> Literal["pass", "fail", "error"]: ...
    @property
    def satisfied(self) -> bool: ...
    @property
    def frames(self) -> int: ...
    @property
    def times(self) -> F64: ...
    @property
    def frame_numbers(self) -> npt.NDArray[np.uint64]: ...
    @property
    def goal_values(self) -> List[Optional[bool]]: ...
    @property
    def goal_margins(self) -> F64:
        """NaN where unknown."""
    @property
    def atoms(self) -> Dict[str, Dict[str, Any]]:
        """Atom text -> ``{"values": [True/False/None], "margins": (F,) float64}``."""
    @property
    def summary(self) -> Dict[str, Any]: ...
    @property
    def labels(self) -> Optional[Dict[str, Any]]: ...
    @property
    def error(self) -> Optional[Dict[str, Any]]: ...
    def __len__(self) -> int: ...

class Episode:
    """A whole log: its scene and frames as dicts."""

    scene: Optional[Dict[str, Any]]
    frames: List[Dict[str, Any]]
    def __len__(self) -> int: ...

def compile(
    text_or_path: SpecSource, domains: Optional[Sequence[SpecSource]] = None
) -> Spec:
    """Compile a spec (text, bytes or a path); raises ``SpecError``."""

def check(
    spec: Union[Spec, SpecSource],
    log_path: Union[str, "os.PathLike[str]"],
    profile: Profile = "libero",
    compare_labels: bool = False,
    *,
    threads: int = 1,
) -> Report:
    """Check one log; raises ``LogError`` (with ``offset`` and the partial ``report``)."""

def read_log(path: Union[str, "os.PathLike[str]"]) -> Episode:
    """Read a whole log; raises ``LogError`` (with ``offset`` and the partial ``episode``)."""
