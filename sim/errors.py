"""The sim package's exceptions: one base class, messages that name the valid options."""


class SimError(Exception):
    """Base of every error raised by sim/."""


class UnknownScenarioError(SimError, KeyError):
    """A scenario name that is not in the registry."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class InvalidInputError(SimError, ValueError):
    """A human input the world cannot apply (unknown body or button, NaN, absurd target)."""


class InvalidCommandError(SimError, ValueError):
    """A robot command with an unknown group, a wrong shape, a non-finite or out-of-range target."""


class UnknownNameError(InvalidInputError, KeyError):
    """A body, site, object or group name the scene does not have (the message lists those it has)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])
