"""The runtime of every rclpy process of the package: QoS, the executor, signals and the one main loop.

:func:`run` is the ``main`` of every executable (plant, controller, monitor,
the standalone recorder, replay, the benchmark's echo), after ros2/demos'
``demo_nodes_py``: rclpy is initialised without its own signal handlers, the
node is built and spun, and on SIGINT/SIGTERM or an external shutdown the node
is closed (a last status, a finalized bag), destroyed and the context shut
down.  The signal handler only *records* the request (:mod:`sdfric_ros.ros.signals`):
no exception is ever raised inside a callback, so a signal cannot be
swallowed by the executor, and the spin loop sees it within one
``spin_once`` timeout (50 ms).  While it shuts down, a process switches the GIL every
0.5 ms instead of 5 ms, so a busy worker thread cannot stretch the shutdown's rclpy calls into seconds.

Errors: an :class:`~sdfric_ros.core.errors.InputError` (a bad parameter, a
malformed params file, an unusable bag) prints one line ``<prog>: error: ...``
and exits 2; any other failure prints one line and exits 1.
"""

from __future__ import annotations

import os
import sys
from typing import Callable, Protocol, Sequence

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.utilities import get_default_context

from sdfric_ros.core.errors import SdfricError, exit_status, one_line
from sdfric_ros.ros.signals import STOP, StopRequest

__all__ = ["RELIABLE", "RELIABLE_ALL", "RELIABLE_DEEP", "LOOP_HISTORY", "StopRequest", "make_executor", "spin", "run",
           "Body"]

#: The GIL switch interval [s] while a process shuts down (Python's default is 5 ms).
SHUTDOWN_SWITCH_INTERVAL = 5e-4
#: Reliable, keep-last 1000: the other publishers (diagnostics) and the lockstep's own subscriptions.
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
#: Reliable, keep-all: readers that must see every message even while they lag (monitor, recorder, replay).
RELIABLE_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
#: The samples a writer of the loop's data keeps for a reliable reader that lags (see :data:`RELIABLE_DEEP`).
LOOP_HISTORY = 100_000
#: Reliable, keep-last :data:`LOOP_HISTORY`: the writers of the loop's data (``/joint_states``, the commands,
#: sim mode's ``/clock``: a recorder may lag).
#: Fast DDS repairs a sample a reader did not get (a full shared-memory port, a process not scheduled) only
#: after its writer's next heartbeat, and only while the writer still holds it: with 1000 kept, a monitor
#: stopped (SIGSTOP) for a 4,001-sample lockstep run missed 2,531 states; with 100,000 it missed none of
#: 20,001. What a writer holds costs ~750 bytes a sample (measured: +15 MB for 20,001 samples held for a
#: stopped reader), so at most ~75 MB; acknowledged samples are released, and the rate is unchanged.
RELIABLE_DEEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LOOP_HISTORY,
                           reliability=ReliabilityPolicy.RELIABLE)


def make_executor(context=None, kind: str | None = None):
    """The executor of every node: ``SDFRIC_EXECUTOR=events`` (default) or ``single``.

    Both are driven by :func:`spin` (``spin_until_future_complete``; the wheel's EventsExecutor.spin()
    busy-loops and ignores signals; its MultiThreadedExecutor starves pub/sub).
    The wheel's EventsExecutor fails with "SystemError: null argument to internal
    routine" on a raw (serialized) subscription whose callback also takes the
    message info, so every raw callback of the package takes the bytes only.
    """
    kind = kind or os.environ.get("SDFRIC_EXECUTOR", "events")
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin(executor, stop: StopRequest | None = None, *, context=None, period: float = 0.05) -> None:
    """Spin the executor's nodes until a stop is requested or the context shuts down.

    ``spin_until_future_complete`` on a future that a steady timer of ``period`` on the first node
    completes once a stop is requested: the executor runs the callbacks without coming back to Python
    between them -- a spin_once per callback costs the in-process ping-pong a sixth of its rate and the
    two-process one a third (``sdfric bench ros``) -- and the timer is Python code at least every
    ``period``, where a signal's handler runs.  The context's shutdown is learnt from its ``on_shutdown``
    callback (``rclpy.ok()`` takes a lock and calls into rcl).
    """
    down: list[bool] = []
    (context or get_default_context()).on_shutdown(lambda: down.append(True))  # at once if shut down already
    stop = StopRequest() if stop is None else stop
    nodes = list(executor.get_nodes())
    if not nodes:
        raise ValueError("spin: the executor has no node")
    done = Future()

    def check() -> None:
        if (stop.requested or down) and not done.done():
            done.set_result(True)
    timer = nodes[0].create_timer(period, check, clock=Clock(clock_type=ClockType.STEADY_TIME))
    try:
        while not done.done() and not down:
            executor.spin_until_future_complete(done, timeout_sec=1.0)
    except ExternalShutdownException:  # the context went down while the executor waited
        pass
    finally:
        nodes[0].destroy_timer(timer)


class Body(Protocol):
    """What a process does with its node instead of spinning it (replay publishes a bag)."""

    def __call__(self, node: Node, stop: StopRequest) -> int | None: ...


def run(prog: str, build: Callable[[Sequence[str]], "Node | Sequence[Node]"], argv: Sequence[str] | None = None, *,
        body: Body | None = None, prepare: Callable[[Sequence[str]], int | None] | None = None) -> int:
    """The main loop of one process: build a node, spin it (or run ``body``) until stopped; the exit status.

    Parameters
    ----------
    prog : str
        The executable's name, the prefix of its one-line errors.
    build : callable
        ``build(argv) -> Node`` (or several nodes: one process, one executor), called after ``rclpy.init``;
        raises InputError for bad input.
    argv : sequence of str, optional
        The full command line (default ``sys.argv``).
    body : callable, optional
        ``body(node, stop) -> exit status`` instead of spinning the node's executor.
    prepare : callable, optional
        ``prepare(argv)``, called before ``rclpy.init`` (``--help``, early validation: params files); an
        exit status it returns ends the process there (``--help``: 0).

    Returns
    -------
    int
        0 on a clean stop, 2 on bad input, 1 on a runtime failure (body's status if it returns one).
    """
    stop = STOP
    stop.install()  # again, in case main() was called without sdfric_ros.ros.entry (python -m, tests)
    args = list(sys.argv if argv is None else argv)
    nodes: list[Node] = []
    executor = None
    code = 0
    try:  # every failure is reported in one line below; the node is closed and destroyed after it
        if prepare is not None:
            early = prepare(args)
            if early is not None:
                return int(early)
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        built = build(args)
        nodes = list(built) if isinstance(built, (list, tuple)) else [built]
        if body is not None:
            code = int(body(nodes[0], stop) or 0)
        else:
            executor = make_executor()
            for node in nodes:
                executor.add_node(node)
            spin(executor, stop)
    except ExternalShutdownException:
        pass
    except Exception as exc:  # one line, never a traceback: InputError exit 2, anything else exit 1
        code = _report(prog, exc)
    stop.ignore()
    # a busy worker thread (the monitor's theory) would take the GIL for a whole 5 ms switch interval after each
    # of the hundreds of GIL-releasing rclpy calls below: seconds of shutdown on a loaded machine (measured: 300
    # such round trips 1.15 s at 5 ms, 0.08-0.2 s at 0.5 ms under two busy processes)
    sys.setswitchinterval(min(sys.getswitchinterval(), SHUTDOWN_SWITCH_INTERVAL))
    for node in nodes:
        try:
            if hasattr(node, "close"):
                node.close()  # a last status, a finalized bag
        except Exception as exc:  # noqa: BLE001 -- reported like any failure; the shutdown still happens
            code = code or _report(prog, exc)
    if executor is not None:
        executor.shutdown(timeout_sec=1.0)
    for node in nodes:
        node.destroy_node()
    rclpy.try_shutdown()
    return code


def _report(prog: str, exc: Exception) -> int:
    """Print one line for ``exc``; its exit status."""
    text = one_line(exc) if isinstance(exc, SdfricError) else f"{type(exc).__name__}: {one_line(exc)}"
    print(f"{prog}: error: {text}", file=sys.stderr)
    return exit_status(exc)
