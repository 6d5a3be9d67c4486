"""``sdfric lifecycle NODE get|configure|activate|deactivate|cleanup|shutdown``: drive a lifecycle node."""

from __future__ import annotations

import argparse

from sdfric_ros.cli.common import real
from sdfric_ros.core.errors import RuntimeFailure

__all__ = ["register"]


def run_lifecycle(args: argparse.Namespace) -> int:
    from sdfric_ros.ros import remote
    if args.transition == "get":
        print(remote.lifecycle_state(args.node, timeout=args.timeout))
        return 0
    accepted, state = remote.change_state(args.node, args.transition, timeout=args.timeout)
    if not accepted:
        raise RuntimeFailure(f"{args.node} refused the transition {args.transition} (state {state})")
    print(f"{args.node}: {args.transition} -> {state}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from sdfric_ros.ros.remote import TRANSITIONS
    p = sub.add_parser("lifecycle", help="a lifecycle node's state, or a transition (no ros2 CLI needed)")
    p.add_argument("node", metavar="NODE", help="e.g. /controller")
    p.add_argument("transition", choices=("get", *TRANSITIONS), metavar="get|" + "|".join(TRANSITIONS))
    p.add_argument("--timeout", type=real("timeout", low=0.0, low_open=True, high=1e5), default=10.0,
                   help="seconds to wait for the node [default 10]")
    p.set_defaults(func=run_lifecycle)
