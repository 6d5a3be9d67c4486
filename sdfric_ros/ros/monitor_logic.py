"""Pure logic of the monitor node -- no rclpy here (:mod:`sdfric_ros.ros.logic` holds the plant's and the
controller's).

:class:`MonitorLogic` runs :class:`~sdfric_ros.core.envelope.EnvelopeEstimator` on header stamps and compares
it with :func:`sdfric_ros.core.point_analysis.analytic` and
:func:`~sdfric_ros.core.point_analysis.predicted_envelope` (the same as ``sdfric analyze``); a theory that
simulates (an extended loop) is computed by :class:`Background` on a worker thread.
"""

from __future__ import annotations

import queue
import threading
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Sequence

from sdfric_ros.core.contracts import DECIDED_ENVELOPES
from sdfric_ros.core.envelope import EnvelopeEstimate, EnvelopeEstimator
from sdfric_ros.core.identification import Identification, Identifier, with_envelope
from sdfric_ros.core.loop_limits import cancellable, eq24_applies, kp_cr_method
from sdfric_ros.core.loop_stability import loop_kp_max
from sdfric_ros.core.parameters import ControlParameters, DiskParameters
from sdfric_ros.core.point_analysis import (MARGIN_KEYS, PredictedEnvelope, analytic, finite_or_none, margins,
                                            predicted_envelope)
from sdfric_ros.core.run_report import flatten, identification_keys, run_keys

__all__ = ["Theory", "theory", "cheap_theory", "Background", "MonitorLogic"]


@dataclass(frozen=True)
class Theory:
    """The theory for one parameter set: the analytic keys and the envelope predicted from ``|x0|``."""

    keys: dict
    predicted: PredictedEnvelope

    @property
    def envelope(self) -> str:
        return self.predicted.envelope


def theory(disk: DiskParameters, control: ControlParameters, x0: float, velocity_amplitude: float) -> Theory:
    """``analytic`` for these parameters and the envelope predicted for the initial amplitude ``x0``."""
    return Theory(dict(analytic("monitor", disk, control, x0, velocity_amplitude)),
                  predicted_envelope(disk, control, x0))


def cheap_theory(disk: DiskParameters, control: ControlParameters) -> bool:
    """Whether the theory is closed form (the paper's loop, quantum aside): else it simulates (about a second)."""
    return eq24_applies(control, disk)


class Background:
    """Values computed on one worker thread, so that a node's executor never waits for a slow theory.

    :meth:`get` returns the value for ``key`` once computed, None while it is being computed (the
    first call submits ``compute``).  The most recent :data:`size` values are kept.  The worker is a daemon
    thread: a process that stops never waits for a computation in progress (a ``ThreadPoolExecutor``'s
    worker is joined at exit -- seconds of a simulated theory between SIGTERM and the exit).

    >>> bg = Background()
    >>> bg.get(("k",), lambda: 42) is None or True, bg.wait(("k",))
    (True, 42)
    """

    size = 16

    def __init__(self) -> None:
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._closing = threading.Event()
        self._values: dict = {}
        self._pending: dict = {}

    def _submit(self, compute) -> Future:
        future: Future = Future()
        self._jobs.put((future, compute))
        if self._thread is None:
            self._thread = threading.Thread(target=self._work, name="theory", daemon=True)
            self._thread.start()
        return future

    def _work(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            future, compute = job
            if not future.set_running_or_notify_cancel():
                continue  # cancelled while it waited: newer inputs came
            try:
                # a simulated limit stops soon after close(); the numpy kernel: no JIT inside a node
                with cancellable(self._closing, kernel="numpy"):
                    future.set_result(compute())
            except BaseException as exc:  # noqa: BLE001 -- reported by get(), never raised in the worker
                future.set_exception(exc)

    def get(self, key, compute):
        """The value of ``key`` (a tuple whose first item names the kind), None while computing.  Submitting a
        key cancels the not yet started ones of its kind: only the newest inputs are worth computing."""
        if key in self._values:
            return self._values[key]
        future = self._pending.get(key)
        if future is None:
            for other, f in list(self._pending.items()):
                if other[0] == key[0] and f.cancel():
                    del self._pending[other]
            self._pending[key] = self._submit(compute)
            return None
        if not future.done():
            return None
        del self._pending[key]
        if future.cancelled():
            return None
        error = future.exception()
        value = error if error is not None else future.result()
        self._values[key] = value
        while len(self._values) > self.size:
            self._values.pop(next(iter(self._values)))
        return value

    def wait(self, key, timeout: float | None = None):
        """The value for ``key`` (already submitted), waiting for it."""
        if key in self._pending:
            self._pending[key].exception(timeout)
        return self.get(key, lambda: None)

    def close(self) -> None:
        """No new computation starts; one in progress stops at its next check (and dies with the process: a
        daemon thread)."""
        self._closing.set()
        for future in self._pending.values():
            future.cancel()
        self._jobs.put(None)


def analytic_inputs_check(disk: DiskParameters, control: ControlParameters) -> None:
    """What the extended theory refuses, raised now (not later on the worker): e.g. a delay of > 100 periods."""
    loop_kp_max(disk, control.sample_period, control.kd, control.input_delay)


class MonitorLogic:
    """Envelope estimation on header stamps (runs, noise, intervals), identification and margins, beside the
    theory for the current parameters -- the keys of ``sdfric analyze`` (:mod:`sdfric_ros.core.run_report`).

    ``hysteresis`` 0 and ``noise`` < 0 are automatic (estimated from the data); ``on_grid`` (sim mode: the
    stamps are j tau) counts the samples that never arrived.  The estimator is fed the times
    ``(stamp - first stamp) * 1e-9`` -- what ``sdfric analyze`` computes from a bag -- so both give the same
    numbers for the same data.
    """

    def __init__(self, disk: DiskParameters, control: ControlParameters, x0: float, velocity_amplitude: float,
                 hysteresis: float = 0.0, rest_time: float = 0.05, on_grid: bool = False,
                 noise: float = -1.0) -> None:
        self.hysteresis, self.rest_time, self.noise = hysteresis, rest_time, noise
        self.on_grid = on_grid  # sim mode: stamps are j tau, so a skipped j is a lost sample
        self.background = Background()
        self.theory_error: str | None = None
        self.set_parameters(disk, control, x0, velocity_amplitude)
        self.reset()

    def set_parameters(self, disk: DiskParameters, control: ControlParameters, x0: float,
                       velocity_amplitude: float) -> None:
        """New theory inputs (validated: a ParameterError leaves the old ones).  The paper's loop is computed at
        once; an extended loop's simulated theory on the background thread (:attr:`theory` None meanwhile)."""
        if not cheap_theory(disk, control):
            analytic_inputs_check(disk, control)
        self.disk, self.control, self.x0, self.velocity_amplitude = disk, control, x0, velocity_amplitude
        self.theory_error = None
        if cheap_theory(disk, control):
            self._theory = theory(disk, control, x0, velocity_amplitude)
            # the first status's margins (cached): worked out now, not in the middle of the transient
            margins(disk, control, x0, velocity_amplitude)
        else:
            self._theory = None
            self._slow(("theory", disk, control, x0, velocity_amplitude),
                       lambda: theory(disk, control, x0, velocity_amplitude))

    def _slow(self, key, compute):
        """A slow value (None while computing); one that failed is None and its error kept in
        :attr:`theory_error` (reported, never raised into the node's callback)."""
        value = self.background.get(key, compute)
        if isinstance(value, BaseException):
            self.theory_error = f"{key[0]} failed: {type(value).__name__}: {value}"
            return None
        return value

    @property
    def theory(self) -> Theory | None:
        """The theory of the current inputs; None while an extended loop's is being computed."""
        if self._theory is not None:
            return self._theory
        return self._slow(("theory", self.disk, self.control, self.x0, self.velocity_amplitude), lambda: None)

    def reset(self) -> None:
        self.estimator = EnvelopeEstimator(self.control.setpoint, self.hysteresis or None, self.rest_time,
                                           noise=self.noise if self.noise >= 0.0 else None)
        self.identifier = Identifier()
        self.t0: int | None = None
        self.last_stamp: int | None = None
        self.out_of_order = 0
        self.last_x: float | None = None
        self.last_command: float | None = None
        self.n_commands = 0
        self.samples_missed = 0
        self._runs = 1

    def new_run(self) -> None:
        """A reset seen outside the data (the plant's ``/plant/reset``): the next sample starts a run."""
        self.estimator.start_run()
        self.identifier.break_run()

    def update(self, stamp: int, x: float, v: float | None = None, effort: float | None = None) -> None:
        """Feed one sample; ``stamp`` is the header stamp [ns] (never the arrival time).

        On the sim-mode grid (``on_grid``) the samples between two consecutive stamps that never
        arrived are counted in ``samples_missed`` (a reader that lagged too far behind the
        publisher's history loses samples silently in the middleware otherwise).
        """
        self.update_many((stamp,), (x,), (v,), (effort,))

    def update_many(self, stamps: Sequence[int], xs: Sequence[float], vs: Sequence[float | None],
                    efforts: Sequence[float | None]) -> None:
        """Feed samples in order, as :meth:`update` one by one (the composed monitor's batches)."""
        estimator, identifier = self.estimator, self.identifier
        feed, identify = estimator.update, identifier.update
        tau_ns = self.control.sample_period * 1e9 if self.on_grid else 0.0
        last, last_x, t0, runs = self.last_stamp, self.last_x, self.t0, self._runs
        grid = round(last / tau_ns) if tau_ns and last is not None else None  # the grid index of ``last``
        try:
            for stamp, x, v, effort in zip(stamps, xs, vs, efforts):
                if t0 is None:
                    t0 = self.t0 = stamp
                if last is not None and stamp <= last:
                    self.out_of_order += 1  # repeated (re-sent) or older stamp: the estimator ignores it
                    continue
                if tau_ns:
                    k = round(stamp / tau_ns)
                    if grid is not None and k - grid > 1:
                        self.samples_missed += k - grid - 1
                    grid = k
                last, last_x = stamp, x
                t = (stamp - t0) * 1e-9
                feed(t, x)
                if estimator.n_runs != runs:  # the estimator started a run (a reset in the data)
                    self._runs = runs = estimator.n_runs
                    identifier.break_run()
                identify(t, x, v, effort)
        finally:
            self.last_stamp, self.last_x = last, last_x

    def command(self, u: float, count: int = 1) -> None:
        """``count`` commands seen, the last of them ``u``."""
        self.last_command = u
        self.n_commands += count

    def estimate(self) -> EnvelopeEstimate:
        return self.estimator.estimate()

    def identification(self, e: EnvelopeEstimate) -> Identification:
        ident = self.identifier.result()
        return with_envelope(ident, e.r, e.r_ci, e.delta, e.delta_ci, self.control.kp, self.control.sample_period)

    def report(self) -> tuple[dict, bool | None]:
        """The diagnostics key/values and whether observation and theory agree (None: undecided yet).

        The current run is reported.  The predicted envelope is classified from the measured first
        amplitude once there is one (as ``sdfric analyze`` does), from ``|x0|`` before; ``agree`` is
        decided only for a confident class (``undecided`` never disagrees).
        """
        e = self.estimate()
        disk, control = self.disk, self.control
        cheap = cheap_theory(disk, control)
        full = self.theory
        th = full.predicted if full is not None else None
        if e.amplitudes:
            first = e.amplitudes[0]
            th = predicted_envelope(disk, control, first) if cheap else self._slow(
                ("envelope", disk, control, float(f"{first:.4g}")), lambda: predicted_envelope(disk, control, first))
        agree = (e.envelope == th.envelope) if th is not None and e.envelope in DECIDED_ENVELOPES else None
        kp = self.control.kp
        ident = self.identification(e)
        identified = identification_keys(ident)
        if ident.identified and ident.inertia > 0 and (ident.viscous_damping or 0) >= 0 \
                and (ident.coulomb_friction or 0) >= 0:
            fs = self.disk.static_friction if self.disk.has_stiction else None
            disk = DiskParameters(ident.inertia, ident.viscous_damping, ident.coulomb_friction,
                                  fs if fs is not None and fs >= ident.coulomb_friction else None)
        first = e.amplitudes[0] if e.amplitudes else self.x0
        out = {
            **run_keys(e, kp, self.t0),
            "n_runs": self.estimator.n_runs, "n_samples": self.estimator.n,
            "t_last": None if self.last_stamp is None or self.t0 is None else (self.last_stamp - self.t0) * 1e-9,
            "last_position": self.last_x, "last_command": self.last_command, "n_commands": self.n_commands,
            "repeated_stamps": self.out_of_order, "samples_missed": self.samples_missed if self.on_grid else None,
            "theory_envelope": th.envelope if th is not None else None,
            "theory_r": finite_or_none(th.r) if th is not None else None,
            "theory_c": finite_or_none(th.c) if th is not None else None,
            "theory_delta": finite_or_none(th.delta) if th is not None else None,
            "theory_pending": full is None and self.theory_error is None,
            "theory_error": self.theory_error,
        }
        for key in ("theta", "p", "sigma", "rho", "vartheta", "region", "frictionless_stable", "df_stable",
                    "coulomb_stable", "x0_cr", "kp_cr", "kp_max", "kp_passivity", "rest_band"):
            out[f"theory_{key}"] = full.keys[key] if full is not None else None
        out["theory_kp_cr_method"] = kp_cr_method(control, self.disk)
        out.update(flatten("identified", identified))
        out["margins_disk"] = "identified" if disk is not self.disk else "configured"
        va = self.velocity_amplitude
        found = margins(disk, control, first, va) if cheap_theory(disk, control) else self._slow(
            ("margins", disk, control, float(f"{abs(first):.4g}"), va), lambda: margins(disk, control, first, va))
        out.update(flatten("margins", dict(found) if found is not None else {k: None for k in MARGIN_KEYS}))
        out["agree"] = agree
        return out, agree
