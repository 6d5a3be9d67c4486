"""``sdfric bench SUITE``: a benchmark suite; its table printed and written into BENCHMARKS.md."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sdfric_ros.bench import SUITES, suite
from sdfric_ros.bench.common import replace_section

__all__ = ["register"]


def run_bench(args: argparse.Namespace) -> int:
    fn, title = suite(args.what)
    body = fn(args.repeat)
    print(body)
    if args.markdown:
        replace_section(Path(args.markdown), args.what, body, title)
        print(f"\nwrote section '{args.what}' of {args.markdown}", file=sys.stderr)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="benchmarks; write their tables into BENCHMARKS.md")
    p.add_argument("what", choices=tuple(SUITES),
                   help="sim: exact simulator vs solve_ivp with events; chart: the 200 x 200 simulated chart, "
                   "batch vs scalar simulator; bag: bag record/analyze throughput vs rosbags; "
                   "ros: the node loop vs raw rclpy")
    p.add_argument("--markdown", metavar="FILE", help="replace this benchmark's section in FILE")
    p.add_argument("--repeat", type=int, default=3)
    p.set_defaults(func=run_bench)
