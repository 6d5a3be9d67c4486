"""Output paths, checked before any computing: a bad extension, a directory, a missing parent is one line."""

from __future__ import annotations

from pathlib import Path

from sdfric_ros.core.errors import ConfigError, ParameterError

__all__ = ["check_output"]


def check_output(path: str | Path, option: str = "--out", formats: tuple[str, ...] | None = None) -> Path:
    """``path`` as a Path once it can be written, else a one-line error naming ``option``.

    Parameters
    ----------
    path : path-like
    option : str
        The command-line option that gave it (the error names it).
    formats : tuple of str, optional
        The allowed extensions (``.png``...), lower case: the check ignores the path's case; None accepts any.

    Returns
    -------
    Path
        ``path`` unchanged (not created or opened).

    Raises
    ------
    ParameterError
        A wrong extension.
    ConfigError
        A directory, or a parent directory that does not exist.

    Examples
    --------
    >>> check_output("out.png", formats=(".png",)).name
    'out.png'
    """
    out = Path(path)
    if formats is not None and out.suffix.lower() not in formats:
        raise ParameterError(f"{option} {str(path)!r}: the extension must be {' or '.join(formats)}")
    if out.is_dir():
        raise ConfigError(f"{option} {str(path)!r} is a directory, not a file")
    if not out.parent.is_dir():
        raise ConfigError(f"{option} {str(path)!r} cannot be written: the directory {str(out.parent)!r} "
                          "does not exist")
    return out
