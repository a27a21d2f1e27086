"""Type stubs of sdm: the Python client of sdmd, a sparse distributed memory for robot arms."""

import builtins
import os
from types import TracebackType
from typing import Any, Dict, List, Literal, Optional, Sequence, Tuple, Type, Union

import numpy as np
import numpy.typing as npt

__version__: str
DEFAULT_DOMAIN: str
DEFAULT_MEMORY: str
MAX_JOINTS: int
#: States a client streams without a flush before ``stream`` raises BacklogError.
UNCONFIRMED_LIMIT: int
MEAN_DISTANCE_EXACT_LIMIT: int

#: Six (or, for a query, up to MAX_JOINTS) numbers: a list, tuple or 1-D numpy array.
Vector = Union[Sequence[float], npt.NDArray[Any]]
Poll = Literal["blocking", "spin"]

class Error(Exception):
    """Base class of every exception the sdm package raises."""

class NoDaemonError(Error, ConnectionError):
    """No sdmd serves the domain."""

    domain: Optional[str]
    def __init__(self, message: str, domain: Optional[str] = ...) -> None: ...

class TimeoutError(Error, builtins.TimeoutError):
    """No answer within the client's timeout."""

    timeout: Optional[float]
    def __init__(self, message: str, timeout: Optional[float] = ...) -> None: ...

class RefusedError(Error):
    """The daemon refused the request with one of the contract's error codes."""

    message: str
    code: Optional[int]
    code_name: Optional[str]
    def __init__(
        self, message: str, code: Optional[int] = ..., code_name: Optional[str] = ...
    ) -> None: ...

class StreamError(RefusedError):
    """A flush found streamed states missing (``stream-gap``) or refused (``samples-refused``)."""

    #: Keys: missing, missing_ranges, refused, refused_samples, applied, message.
    report: Optional[Dict[str, Any]]
    def __init__(
        self,
        message: str,
        code: Optional[int] = ...,
        code_name: Optional[str] = ...,
        report: Optional[Dict[str, Any]] = ...,
    ) -> None: ...

class ShuttingDownError(RefusedError):
    """The daemon is stopping (``shutting-down``); nothing was changed."""

class LimitReachedError(RefusedError):
    """A limit of the daemon is reached (``limit-reached``), e.g. every client slot is taken
    (raised with ``sdmd --max-clients``)."""

class InvalidInputError(RefusedError, ValueError):
    """Refused before sending, with the code the daemon would have used."""

class IpcError(Error):
    """Shared-memory IPC failed."""

class NotDeliveredError(IpcError):
    """flush() could not hand every streamed state to a daemon within its timeout."""

    stream_seq: Optional[int]
    count: Optional[int]
    def __init__(
        self, message: str, stream_seq: Optional[int] = ..., count: Optional[int] = ...
    ) -> None: ...

class BacklogError(Error):
    """UNCONFIRMED_LIMIT states were streamed without a flush; nothing was sent."""

    limit: Optional[int]
    def __init__(self, message: str, limit: Optional[int] = ...) -> None: ...

class PermissionDeniedError(Error, PermissionError):
    """The daemon runs as another user; its shared memory is private to that user."""

    domain: Optional[str]
    owner_uid: Optional[int]
    uid: Optional[int]
    def __init__(
        self,
        message: str,
        domain: Optional[str] = ...,
        owner_uid: Optional[int] = ...,
        uid: Optional[int] = ...,
    ) -> None: ...

class Prediction:
    """The memory's answer to "where does the arm go next from here?"."""

    @property
    def joints(self) -> Optional[npt.NDArray[np.float64]]:
        """Predicted joint angles j1..j6 in degrees (read-only), or None."""
    @property
    def pose(self) -> Optional[npt.NDArray[np.float64]]:
        """Predicted x, y, z (m), roll, pitch, yaw (°) (read-only), or None."""
    @property
    def seq_id(self) -> Optional[int]:
        """The demonstration the predicted state belongs to."""
    @property
    def index(self) -> Optional[int]:
        """The predicted state's index in its demonstration."""
    @property
    def neighbours(self) -> int:
        """Locations within the activation radius."""
    @property
    def nearest(self) -> Optional[float]:
        """Distance to the closest location (None in an empty memory)."""
    @property
    def second_nearest(self) -> Optional[float]:
        """Distance to the second closest location."""
    @property
    def mean_distance(self) -> Optional[float]:
        """Average distance to all locations (None if empty or not computed: with
        mean_distance=False, or in an arithmetic memory above MEAN_DISTANCE_EXACT_LIMIT
        locations unless mean_distance=True)."""
    @property
    def fell_back(self) -> bool:
        """The neighbourhood was empty; the state is the nearest location's datum."""
    @property
    def engine_time(self) -> float:
        """Seconds the daemon's engine spent."""
    @property
    def round_trip(self) -> float:
        """Seconds from request to decoded answer, measured in Rust."""
    @property
    def jump(self) -> Optional[Dict[str, Any]]:
        """The jump detected, {"step", "limit", "action": "flag"|"clamp"|"refuse"}, or None."""
    @property
    def flags(self) -> Tuple[str, ...]:
        """Conditions of the answer: "fell-back", "no-neighbours", "no-state", "jumped"."""

class Client:
    """A connection to one memory of a running sdmd (see help(sdm.Client))."""

    def __init__(
        self,
        domain: str = "sdm",
        memory: str = "arm",
        timeout: float = 5.0,
        *,
        poll: Poll = "blocking",
        zenoh_connect: Optional[str] = None,
        stream_wait: float = 0.001,
    ) -> None: ...
    @property
    def domain(self) -> str: ...
    @property
    def memory(self) -> str: ...
    @property
    def timeout(self) -> float: ...
    @timeout.setter
    def timeout(self, seconds: float) -> None: ...
    @property
    def closed(self) -> bool: ...
    @property
    def settings(self) -> Dict[str, Any]: ...
    @property
    def daemon(self) -> Dict[str, Any]: ...
    def stream(
        self,
        seq_id: int,
        index: int,
        joints: Vector,
        pose: Optional[Vector] = None,
        *,
        last: bool = False,
    ) -> None: ...
    def flush(self) -> Dict[str, Any]: ...
    def end_sequence(self, seq_id: int) -> None: ...
    def write(
        self, seq_id: int, index: int, joints: Vector, pose: Optional[Vector] = None
    ) -> None: ...
    def predict(
        self, joints: Vector, *, mean_distance: Optional[bool] = None, fallback: bool = True
    ) -> Prediction: ...
    def new_sequence(self) -> int: ...
    def predict_with_history(
        self,
        joints: Vector,
        earlier: Sequence[Vector],
        *,
        mean_distance: Optional[bool] = None,
        fallback: bool = True,
    ) -> Prediction: ...
    def predict_next(self, joints: Vector) -> Prediction: ...
    def reset_history(self) -> None: ...
    def seed_history(self, earlier: Sequence[Vector]) -> None: ...
    def stats(self) -> Dict[str, Any]: ...
    def snapshot(self) -> Dict[str, Any]: ...
    def close(self) -> None: ...
    def __enter__(self) -> "Client": ...
    def __exit__(
        self,
        kind: Optional[Type[BaseException]] = None,
        value: Optional[BaseException] = None,
        traceback: Optional[TracebackType] = None,
    ) -> bool: ...

class Control:
    """Administration of a running sdmd: list, create and drop memories, status."""

    def __init__(
        self,
        domain: str = "sdm",
        timeout: float = 5.0,
        *,
        poll: Poll = "blocking",
        zenoh_connect: Optional[str] = None,
    ) -> None: ...
    @property
    def domain(self) -> str: ...
    def status(self) -> Dict[str, Any]: ...
    def list(self) -> List[str]: ...
    def create(
        self,
        name: str,
        *,
        mode: Optional[Literal["arithmetic", "binary", "sum-code"]] = None,
        radius: Optional[float] = None,
        capacity: Optional[int] = None,
        min_active: Optional[int] = None,
        novelty: Optional[float] = None,
        learning_rate: Optional[float] = None,
        storage: Optional[Literal["single-bit", "counters"]] = None,
        read: Optional[Literal["mean", "majority"]] = None,
        fallback: Optional[Literal["nearest", "none"]] = None,
        reallocation: Optional[Literal["random", "least-recently-used"]] = None,
        seed: Optional[int] = None,
        joints: Optional[int] = None,
        joint_range: Optional[Tuple[float, float, float]] = None,
        per_joint: Optional[Sequence[Optional[Tuple[float, float, float]]]] = None,
        folds: Optional[int] = None,
        read_gain: Optional[float] = None,
        min_step: Optional[float] = None,
        max_step: Optional[float] = None,
        jump: Optional[Literal["flag", "clamp", "refuse"]] = None,
    ) -> Dict[str, Any]: ...
    def drop(self, name: str) -> None: ...
    def close(self) -> None: ...
    def __enter__(self) -> "Control": ...
    def __exit__(
        self,
        kind: Optional[Type[BaseException]] = None,
        value: Optional[BaseException] = None,
        traceback: Optional[TracebackType] = None,
    ) -> bool: ...


def read_bag(
    path: Union[str, "os.PathLike[str]"],
    joints: Sequence[str],
    *,
    topic: str = "/joint_states",
    rest_s: float = 1.0,
    rest_band: float = 0.05,
    prismatic: Sequence[str] = (),
) -> List[List[Tuple[float, List[float]]]]:
    """Demonstrations of a rosbag2 recording (MCAP or SQLite3), read by sim-arm's reader: the
    JointState messages of `topic`, `joints` picked by name in that order, degrees (mm for
    `prismatic`), split where the arm rests longer than `rest_s` or no message came for that
    long; messages naming none of `joints` are skipped. Each take is a list of
    (seconds from its start, joints). Raises InvalidInputError for a missing topic or joint,
    another message type, a corrupt file, naming where the message is stored (byte offset of
    its MCAP record or chunk, or SQLite3 row)."""
    ...
