"""User-facing errors.

A :class:`UserError` is a mistake in what the user gave us (a spec, an expression, an env that
returns NaN). The CLI prints its one-line message and exits with status 2, without a
traceback. Anything else is a bug of ours and keeps its traceback.
"""

from __future__ import annotations


class UserError(Exception):
    """A mistake in the user's input; printed as one line, exit status 2."""

    exit_code = 2


class ExprError(UserError):
    """An invalid expression; ``col`` is the 1-based column of the offending token."""

    def __init__(self, message: str, col: int | None = None, source: str | None = None):
        self.message = message
        self.col = col
        self.source = source
        where = f"col {col}: " if col is not None else ""
        super().__init__(f"{where}{message}")


class SpecError(UserError):
    """An invalid spec, located as ``file:line:col: field.path: message``."""

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        line: int | None = None,
        col: int | None = None,
        path: str | None = None,
    ):
        self.message = message
        self.file = file
        self.line = line
        self.col = col
        self.path = path
        super().__init__(self.format())

    def format(self) -> str:
        where = self.file or "<spec>"
        if self.line is not None:
            where += f":{self.line}"
            if self.col is not None:
                where += f":{self.col}"
        named = self.path and self.message.startswith(f"{self.path}:")  # said once
        field = f" {self.path}:" if self.path and not named else ""
        return f"{where}:{field} {self.message}"


class MethodError(Exception):
    """A method or its backend cannot do what the spec asks; located at the spec field ``path``
    by the loader, which raises it as a :class:`SpecError`."""

    def __init__(self, path: list[str], message: str):
        super().__init__(message)
        self.path, self.message = path, message


class RunError(UserError):
    """A training run stopped because of bad data at run time (NaN observations, a diverging
    reward network, a NaN metric component); the last good checkpoint is left intact."""


class MissingExtraError(ImportError, UserError):
    """An optional extra (``metricwrap[driving]``, ``[smarts]``, ``[rsl-rl]``, ...) is not
    installed: an ImportError, so callers may catch it as one, that the CLI prints as one line
    naming the install command (exit status 2)."""
