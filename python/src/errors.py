"""The exceptions of the sdm package.

They are written in Python, not with PyO3's exception macro, because several have two bases
(``sdm.TimeoutError`` is also the built-in ``TimeoutError``, ``sdm.InvalidInputError`` also a
``ValueError``), so that code that does not know sdm still catches them sensibly.
"""

import builtins


class Error(Exception):
    """Base class of every exception the sdm package raises."""


class NoDaemonError(Error, ConnectionError):
    """No sdmd serves the domain (it is not running, or it stopped).

    Attributes:
        domain: the domain that was tried, or None when unknown.
    """

    def __init__(self, message, domain=None):
        super().__init__(message)
        self.domain = domain

    def __reduce__(self):
        return (type(self), (str(self), self.domain))


class TimeoutError(Error, builtins.TimeoutError):
    """No answer from the daemon within the client's timeout.

    A daemon that restarts within the timeout is not an error: the request is sent again.

    Attributes:
        timeout: the timeout that passed, in seconds.
    """

    def __init__(self, message, timeout=None):
        super().__init__(message)
        self.timeout = timeout

    def __reduce__(self):
        return (type(self), (str(self), self.timeout))


class RefusedError(Error):
    """The daemon refused the request, with one of the contract's error codes; nothing changed.

    Attributes:
        code: the contract's error code (an int, as on the wire; see proto/LAYOUT.md).
        code_name: its stable name, e.g. ``"out-of-range"`` or ``"wrong-dimension"``.
        message: the daemon's explanation.
    """

    def __init__(self, message, code=None, code_name=None):
        super().__init__(message)
        self.message = message
        self.code = code
        self.code_name = code_name

    def __reduce__(self):
        return (type(self), (self.message, self.code, self.code_name))


class InvalidInputError(RefusedError, ValueError):
    """The input was refused before it was sent, with the code the daemon would have used.

    Raised where no answer would come back to report it (a streamed state with a NaN), or
    where the request cannot be expressed on the wire at all (seven joints in a state, too
    many joints in a query, a bad memory name, an unknown mode).
    """


class IpcError(Error):
    """Shared-memory IPC failed: a service or port could not be set up or used."""


class NotDeliveredError(IpcError):
    """A streamed state reached no daemon (none subscribed, or its buffer was full).

    The daemon sees the hole in the stream's sequence numbers; ``flush()`` reports it as a
    ``RefusedError`` with code ``stream-gap``.

    Attributes:
        stream_seq: the lost sample's number in this client's stream.
    """

    def __init__(self, message, stream_seq=None):
        super().__init__(message)
        self.stream_seq = stream_seq

    def __reduce__(self):
        return (type(self), (str(self), self.stream_seq))


for _cls in (
    Error,
    NoDaemonError,
    TimeoutError,
    RefusedError,
    InvalidInputError,
    IpcError,
    NotDeliveredError,
):
    _cls.__module__ = "sdm"
del _cls
