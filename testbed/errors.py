"""The testbed's exception types: one for what a user wrote, one for what the code broke."""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input: a scenario file, an aircraft, a flag.

    The message is one line naming the file, the key and what was expected; the CLI prints it
    and exits with code 2.
    """

    def __init__(self, message: str, *, file: str | None = None, key: str | None = None):
        self.message = message
        self.file = file
        self.key = key
        where = ""
        if file is not None:
            where = f"{file}: "
        if key is not None:
            where += f"{key}: "
        super().__init__(f"{where}{message}")

    def renamed(self, names: dict[str, str]) -> "InputError":
        """The same error with its key renamed (an API parameter to the flag a user typed)."""
        return InputError(self.message, file=self.file, key=names.get(self.key or "", self.key))


class InternalError(RuntimeError):
    """A broken internal invariant (a bug, not bad input): the run is recorded as failed and the
    CLI exits with code 3."""
