"""The project's error types: every refusal of bad input is one of these.

All of them subclass ``ValueError`` as well, so code that caught ``ValueError`` keeps working.
The command line prints their message on one line and exits with status 2.
"""

from __future__ import annotations

__all__ = ["TiltcopterError", "InputError", "DescriptionError", "OutputError", "ResourceError", "MAX_MESSAGE"]

MAX_MESSAGE = 1000
"""Longest error message, characters."""


class TiltcopterError(Exception):
    """Base of every error tiltcopter raises on purpose."""


class InputError(TiltcopterError, ValueError):
    """An argument, array or file was refused; the message names it, the value and what was expected.

    The message is kept to one line of at most ``MAX_MESSAGE`` characters (a quoted array or a
    long value cannot break it over lines or flood a terminal)."""

    def __init__(self, message: object = "", *args):
        text = " ".join(str(message).split())
        if len(text) > MAX_MESSAGE:
            text = text[: MAX_MESSAGE - 20] + " ... " + text[-15:]
        super().__init__(text, *args)


class DescriptionError(InputError):
    """A description (vehicle, controller set-up, wind, scenario) was refused; the message names the
    source, field and reason."""


class OutputError(InputError):
    """An output path cannot be used (missing folder, taken run folder, not writable)."""


class ResourceError(InputError):
    """A request would need more memory (or other resources) than the machine has; the message gives the estimate."""
