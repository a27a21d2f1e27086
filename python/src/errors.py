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


class StreamError(RefusedError):
    """A flush (or end of sequence) found streamed states that never arrived (code
    ``stream-gap``) or that the daemon refused (code ``samples-refused``). Each such event is
    reported once: the next flush reports only what happened after it. (A daemon that
    restarted under the stream and asks for states again, code ``resend-needed``, is
    answered by the client itself and not raised.)

    Attributes:
        report: a dict: ``missing`` (states that never arrived), ``missing_ranges`` (the
            first missing ranges of stream numbers, inclusive pairs), ``refused`` (states
            refused), ``refused_samples`` (the stream numbers of the first refused ones),
            ``applied`` (states applied since the previous report), ``next_seq`` (the stream
            number the daemon expects next) and ``message`` (the daemon's first reasons).
    """

    def __init__(self, message, code=None, code_name=None, report=None):
        super().__init__(message, code, code_name)
        self.report = report

    def __reduce__(self):
        return (type(self), (self.message, self.code, self.code_name, self.report))


class ShuttingDownError(RefusedError):
    """The daemon is stopping (code ``shutting-down``); nothing was changed. A supervisor
    restarting it, or another daemon on the domain, answers again: retry later."""


class LimitReachedError(RefusedError):
    """A limit of the daemon is reached (code ``limit-reached``): every client slot of the
    memory or of the daemon's control service is taken (the message names the limit and
    ``sdmd --max-clients``, which raises it), the daemon hosts its maximum of memories, or
    a setting exceeds its documented maximum. Nothing was changed."""


class InvalidInputError(RefusedError, ValueError):
    """The input was refused before it was sent, with the code the daemon would have used.

    Raised where no answer would come back to report it (a streamed state with a NaN), or
    where the request cannot be expressed on the wire at all (seven joints in a state, too
    many joints in a query, a bad memory name, an unknown mode).
    """


class IpcError(Error):
    """Shared-memory IPC failed: a service or port could not be set up or used."""


class NotDeliveredError(IpcError):
    """``flush()`` (or ``end_sequence()``) could not hand every streamed state to a daemon
    within the timeout: none is running, or it stayed paused or full.

    Nothing is lost yet: the states stay queued, in order, and go out as soon as a daemon
    takes them; call ``flush()`` again once the daemon is back. The message names the states
    (stream numbers, and sequence id and index of the first and the last).

    Attributes:
        stream_seq: the first undelivered state's number in this client's stream.
        count: how many states are undelivered.
    """

    def __init__(self, message, stream_seq=None, count=None):
        super().__init__(message)
        self.stream_seq = stream_seq
        self.count = count

    def __reduce__(self):
        return (type(self), (str(self), self.stream_seq, self.count))


class BacklogError(Error):
    """The client holds as many unconfirmed states as it keeps (a daemon away for long, or no
    flush for long); this one was not queued. Call ``flush()`` once a daemon is back, then
    stream again.

    Attributes:
        limit: how many unconfirmed states a client keeps.
    """

    def __init__(self, message, limit=None):
        super().__init__(message)
        self.limit = limit

    def __reduce__(self):
        return (type(self), (str(self), self.limit))


class PermissionDeniedError(Error, PermissionError):
    """The daemon runs as another user, and its shared memory is private to that user: run
    this process as the daemon's user.

    Attributes:
        domain: the daemon's domain.
        owner_uid: the user the daemon's files belong to.
        uid: this process's user.
    """

    def __init__(self, message, domain=None, owner_uid=None, uid=None):
        super().__init__(message)
        self.domain = domain
        self.owner_uid = owner_uid
        self.uid = uid

    def __reduce__(self):
        return (type(self), (str(self), self.domain, self.owner_uid, self.uid))


for _cls in (
    Error,
    NoDaemonError,
    TimeoutError,
    RefusedError,
    StreamError,
    ShuttingDownError,
    InvalidInputError,
    IpcError,
    NotDeliveredError,
    BacklogError,
    PermissionDeniedError,
    LimitReachedError,
):
    _cls.__module__ = "sdm"
del _cls
