"""The ``sdfric`` command line (docs/design.md, "CLI"). SI units everywhere.

Exit status: 0 success; 2 bad input (any :class:`~sdfric_ros.core.errors.InputError`),
with one line ``sdfric: error: ...`` on stderr naming the parameter and what is
allowed; 1 runtime failure (one line too, never a traceback); 130 interrupted.
Each command group is a module of this package with a ``register(subparsers)``.
"""

from __future__ import annotations

import sys
from typing import Sequence

from sdfric_ros.cli import analysis, analyze, bench, chart, lifecycle, loop, param, simulate, sweep
from sdfric_ros.cli.common import Parser
from sdfric_ros.core.errors import SdfricError, exit_status, one_line

__all__ = ["PROG", "build_parser", "main"]

PROG = "sdfric"
#: The command groups, in the order ``sdfric --help`` lists them.
COMMANDS = (analysis, simulate, chart, sweep, analyze, loop, param, lifecycle, bench)


def build_parser() -> Parser:
    parser = Parser(prog=PROG, description="Digital position control with viscous damping and Coulomb "
                                           "friction: stability analysis and exact simulation (SI units).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    for module in COMMANDS:
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"{PROG}: error: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except Exception as exc:  # one line, never a traceback; the error's family chooses the exit status
        text = one_line(exc) if isinstance(exc, SdfricError) else f"{type(exc).__name__}: {one_line(exc)}"
        print(f"{PROG}: error: {text}", file=sys.stderr)
        return exit_status(exc)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
