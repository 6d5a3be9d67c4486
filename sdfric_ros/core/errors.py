"""The one error family of the package, chosen by meaning (docs/design.md, "Errors").

Every error a user can cause is an :class:`InputError` (the CLI exits 2 with
one line ``sdfric: error: ...`` naming the value and what is allowed); a
failure of the run itself is a :class:`RuntimeFailure` (exit 1).  Both derive
from :class:`SdfricError`.  The CLI catches them once, in
:func:`sdfric_ros.cli.main.main`; the nodes catch them once, in
:func:`sdfric_ros.ros.runtime.run`.

Examples
--------
>>> issubclass(ParameterError, InputError), issubclass(BagError, InputError)
(True, True)
>>> exit_status(ConfigError("x")), exit_status(RuntimeFailure("y"))
(2, 1)
"""

from __future__ import annotations

__all__ = ["SdfricError", "InputError", "ParameterError", "ConfigError", "BagError", "UsageError",
           "RuntimeFailure", "BagWriteError", "exit_status", "one_line"]


class SdfricError(Exception):
    """Base of every error raised on purpose by sdfric_ros."""


class InputError(SdfricError, ValueError):
    """Bad input: a value out of range, a malformed file, a bag that cannot be read (exit 2)."""


class ParameterError(InputError):
    """A parameter value is out of its allowed range; the message names both."""


class ConfigError(ParameterError):
    """A configuration file is missing, unreadable or malformed."""


class BagError(InputError):
    """A bag cannot be read or created; the message is one line naming the file and the reason."""


class UsageError(InputError):
    """A command line that cannot be parsed (unknown option, missing argument, conflict)."""


class RuntimeFailure(SdfricError, RuntimeError):
    """The run itself failed (a loop that did not complete, a disk that filled up): exit 1."""


class BagWriteError(RuntimeFailure):
    """Writing a bag failed while recording (disk full, I/O error): reported, never raised into a callback."""


def exit_status(exc: BaseException) -> int:
    """2 for an :class:`InputError`, 1 for anything else.

    Parameters
    ----------
    exc : BaseException
        The exception that ended the command.

    Returns
    -------
    int
        The process exit status.
    """
    return 2 if isinstance(exc, InputError) else 1


def one_line(message: object) -> str:
    """The message with all white space (newlines included) folded to single spaces.

    Parameters
    ----------
    message : object
        An exception or any value (``str`` of it is taken).

    Returns
    -------
    str
        Without leading or trailing white space.

    Examples
    --------
    >>> one_line(ValueError("  bad   value "))
    'bad value'
    """
    return " ".join(str(message).split())
