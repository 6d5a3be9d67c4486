"""``sdfric param list|get|set NODE ...``: a running node's parameters, without the ``ros2`` CLI.

Works in the environment's graph: set ``ROS_DOMAIN_ID`` (and
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) as for the nodes.
"""

from __future__ import annotations

import argparse

from sdfric_ros.cli.common import real
from sdfric_ros.core.diagnostics import to_text
from sdfric_ros.core.errors import ParameterError

__all__ = ["register"]


def run_param(args: argparse.Namespace) -> int:
    from sdfric_ros.ros import remote
    if args.verb == "list":
        for name in remote.list_parameters(args.node, timeout=args.timeout):
            print(name)
    elif args.verb == "get":
        if not args.name:
            raise ParameterError("sdfric param get NODE NAME [NAME ...]: name a parameter")
        values = remote.get_parameters(args.node, args.name, timeout=args.timeout)
        for name, value in values.items():
            print(f"{name}: {to_text(value) if value is not None else '(not declared)'}")
    else:
        if len(args.name) != 2:
            raise ParameterError("sdfric param set NODE NAME VALUE: one name and one value")
        name, text = args.name
        refused = remote.set_parameter(args.node, name, text, timeout=args.timeout)
        if refused:
            raise ParameterError(f"{args.node} refused {name} = {text}: {refused}")
        print(f"set {name} = {text} on {args.node}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("param", help="list, get or set a running node's parameters (no ros2 CLI needed)")
    p.add_argument("verb", choices=("list", "get", "set"), metavar="list|get|set")
    p.add_argument("node", metavar="NODE", help="e.g. /controller")
    p.add_argument("name", nargs="*", metavar="NAME [VALUE]", help="get: names; set: NAME VALUE")
    p.add_argument("--timeout", type=real("timeout", low=0.0, low_open=True, high=1e5), default=10.0,
                   help="seconds to wait for the node [default 10]")
    p.set_defaults(func=run_param)
