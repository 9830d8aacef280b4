"""User-facing errors: each subclass maps to one documented CLI exit code.

Every failure a user can cause raises a `WakeupError` subclass whose message says what was
wrong and what to do. The CLI prints the message (no traceback) and exits with `exit_code`.

An error about one option value names the option as the library spells it (`option`, e.g.
``texture_size`` or ``motion.fps``, a field of `BuildOptions` and its parts); the message
reads ``"texture_size: must be ..."`` and the CLI says its own flag instead
(``--texture-size: must be ...``, `exporter.cli.common.FLAGS`). An error that asks the user
to check some inputs names them in `see` (``see=("mask", "annotations")``): the message
ends ``(see: mask, annotations)``, on the command line ``(see: --mask, --annotations)``.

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
    `problem`: the message without the option's name; `see`: the options whose inputs the
    user should check.
    """

    exit_code = 2

    def __init__(
        self, message: str = "", *, option: str | None = None, see: tuple[str, ...] = ()
    ) -> None:
        self.option = option
        self.problem = message
        self.see = tuple(see)
        super().__init__(self.render(lambda name: name))

    def render(self, name) -> str:
        """The message with each option called `name(option)` (the CLI passes its flags)."""
        text = self.problem if self.option is None else f"{name(self.option)}: {self.problem}"
        return text + (f" (see: {', '.join(map(name, self.see))})" if self.see else "")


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
