"""``sdfric bench SUITE``: a benchmark suite; its table printed and written into BENCHMARKS.md."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sdfric_ros.bench import SUITES, suite
from sdfric_ros.bench.common import replace_section
from sdfric_ros.cli.common import int_in
from sdfric_ros.core.files import check_output
from sdfric_ros.core.errors import ConfigError

__all__ = ["register"]


def run_bench(args: argparse.Namespace) -> int:
    if args.markdown:
        check_output(args.markdown, "--markdown", formats=(".md",))  # before minutes of measuring
    fn, title = suite(args.suite)
    body = fn(args.repeat)
    print(body)
    if args.markdown:
        try:
            replace_section(Path(args.markdown), args.suite, body, title)
        except OSError as exc:
            raise ConfigError(f"--markdown {args.markdown!r} cannot be written: {exc.strerror or exc}") from None
        print(f"\nwrote section '{args.suite}' of {args.markdown}", file=sys.stderr)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="benchmarks; write their tables into BENCHMARKS.md")
    p.add_argument("suite", choices=tuple(SUITES), metavar="SUITE",
                   help="sim: exact simulator vs solve_ivp with events; chart: the 200 x 200 simulated chart, "
                   "batch vs scalar simulator; bag: bag record/analyze throughput vs rosbags; "
                   "ros: the node loop vs raw rclpy; signals: 20 SIGINT + 20 SIGTERM per node under load; soak: "
                   "1,000,000 lockstep samples; realtime: 10 minutes at tau = 1 ms; disk: the recorder at 10x the "
                   "loop's rate onto a throttled disk; sweep: the compiled kernel vs numpy vs scalar, Dask on 1 and 2 "
                   "workers, the 1000 x 1000 grid; estimator: accuracy of the envelope estimator and the identification "
                   "against noise and encoders")
    p.add_argument("--markdown", metavar="FILE", help="replace this benchmark's section in FILE")
    p.add_argument("--repeat", type=int_in("repeat", 1, 100), default=3, help="best of N runs (sim, chart, bag) or N rounds (ros); the long suites run once [default 3]")
    p.set_defaults(func=run_bench)
