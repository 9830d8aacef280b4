"""User-facing errors: each subclass maps to one documented CLI exit code.

Every failure a user can cause raises a `WakeupError` subclass whose message says what was
wrong and what to do. The CLI prints the message (no traceback) and exits with `exit_code`.
"""

from __future__ import annotations


class WakeupError(Exception):
    """Base of every error a user can cause; never raised for programming bugs."""

    exit_code = 2


class UsageError(WakeupError):
    """Bad command-line arguments or option values (unknown clip, bad size, ...)."""

    exit_code = 2


class InputError(WakeupError):
    """An input file is missing, unreadable or malformed (image, BVH, annotations, asset)."""

    exit_code = 3


class OutputError(WakeupError):
    """The output cannot be written (exists without --overwrite, unwritable folder)."""

    exit_code = 4


class OperatingRangeError(WakeupError):
    """The photo is outside the method's operating range (no person, cropped body, ...)."""

    exit_code = 5


class NotImplementedYet(WakeupError):
    """A requested feature is not built yet; the message names it."""

    exit_code = 6


class ValidationFailed(WakeupError):
    """An asset failed validation rules (`wakeup validate`, or `build` on its own output)."""

    exit_code = 1
