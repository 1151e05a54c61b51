"""The server package's exceptions: one base class; the app turns them into HTTP errors."""


class ServerError(Exception):
    """Base of every error raised by server/."""


class SessionStateError(ServerError):
    """A control (start, pause, resume, stop) that the session's current state does not allow."""


class SessionLimitError(ServerError):
    """Too many live sessions at once: stop one first."""


class SessionStartError(ServerError):
    """A live session's world or viewer could not be created."""


class QueueFullError(ServerError):
    """The session's input queue refused an event (a flood): slow down."""


class InvalidRequestError(ServerError):
    """A request the server cannot carry out as asked (an unknown protocol, a participant out of range)."""
