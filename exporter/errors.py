"""User-facing errors: each subclass maps to one documented CLI exit code.

Every failure a user can cause raises a `WakeupError` subclass whose message says what was
wrong and what to do. The CLI prints the message (no traceback) and exits with `exit_code`.

An error about one option value names the option as the library spells it (`option`, e.g.
``texture_size`` or ``motion.fps``, a field of `BuildOptions` and its parts); the message
reads ``"texture_size: must be ..."`` and the CLI says its own flag instead
(``--texture-size: must be ...``, `exporter.cli.common.FLAGS`).

Examples
--------
>>> err = UsageError("must be a power of two, got 1000", option="texture_size")
>>> str(err)
'texture_size: must be a power of two, got 1000'
>>> err.option, err.problem
('texture_size', 'must be a power of two, got 1000')
"""

from __future__ import annotations


class WakeupError(Exception):
    """Base of every error a user can cause; never raised for programming bugs.

    `option`: the option whose value is wrong (None when the error is not about one);
    `problem`: the message without the option's name.
    """

    exit_code = 2

    def __init__(self, message: str = "", *, option: str | None = None) -> None:
        super().__init__(message if option is None else f"{option}: {message}")
        self.option = option
        self.problem = message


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
