"""Vibration-envelope estimation from measured positions: runs, half-cycle amplitudes, A_{k+1} = r A_k - c.

The signed half-cycle amplitudes ``A_k`` are the successive extrema of the
angle about the setpoint (velocity-zero positions), the sign alternated so that
``A_0 > 0``.  A robust fit of ``A_{k+1} = r A_k - c`` over consecutive pairs
(:mod:`sdfric_ros.core.halfcycle_fit`) gives the envelope shape with 95 %
intervals; theory says ``r = rho^{pi/vartheta}`` and ``c = Delta (1 + r)``.  With
``q = (1 - r) A_0 / c`` (docs/design.md, "Envelope classes"): ``concave``
(q < -0.05), ``linear`` (|q| <= 0.05), ``convex`` (q > 0.05), ``growing``
(amplitudes increase), named only when q's interval is clear of the limits,
else ``undecided``; ``rest`` (no motion), ``too_few_cycles``.

Real sensor data (docs/design.md, "Envelope estimation on measured data"):

* **Noise and encoder step.** sigma-hat (:class:`~sdfric_ros.core.noise.NoiseEstimator`)
  and q-hat (:class:`~sdfric_ros.core.noise.LatticeEstimator`) come from the data;
  the reversal hysteresis is ``max(K_SIGMA sigma-hat, K_QUANTUM q-hat)``, updated
  with every window of samples, unless given (``hysteresis``; ``noise`` fixes
  sigma-hat).  The first reversal of a run waits for the first noise window.
* **Rest first.** The disk is at rest once ``rest_time`` of samples span less
  than the hysteresis; then the robust centre (median) and scale (MAD) of that
  window fix the rest position, ``t_rest`` is where the approach ends (a fitted parabola's vertex,
  :func:`~sdfric_ros.core.extrema.refine_stop`, else where the samples entered the band for good), no
  reversal counts during the rest, however long; the rest position is the last extremum.
* **Extrema** are refined by a least-squares parabola through the samples within
  ``2 h`` of the extreme (three at least); on a plateau of equal samples (an
  encoder count) the extreme is the plateau's middle.  Data that begin mid-swing
  (:func:`~sdfric_ros.core.extrema.starts_in_motion`) start at the next reversal.  On an encoder
  lattice or under noise every reversal is then refitted from the whole run, with one damped oscillation
  shared by the half-cycles (:func:`~sdfric_ros.core.oscillation_fit.refine_amplitudes`), where that model
  fits the data.
* **Runs.** A new run starts when the disk moves again after a rest (a reset, a
  new setpoint) or the velocity jumps impossibly (a reset in motion); each run
  has its own estimate (:meth:`EnvelopeEstimator.runs`), ``t_rest`` relative to
  the run's first sample.
* **Setpoint.** The data's own centre (the median of (e_k + 2 e_{k+1} + e_{k+2})/4
  over consecutive extrema) is compared with the given setpoint; a mismatch is a
  warning, and the amplitudes are then measured about the data's centre.  Below
  four reversals there is no centre: a motion not about the setpoint (a reversal
  short of it, a rest farther from it than the last reversal) is then a warning
  and ``undecided``.

The estimator is incremental -- feed samples with :meth:`EnvelopeEstimator.update`
(or arrays with :meth:`~EnvelopeEstimator.update_many`), read
:meth:`EnvelopeEstimator.estimate` at any time -- and every decision depends only
on the samples so far, in order: the monitor node (sample by sample) and
:func:`estimate_envelope` (a whole bag) give the same result for the same data.
Memory is bounded (a ring of :data:`BUFFER` samples, a histogram, the extrema).

Examples
--------
>>> from sdfric_ros.core.config import load_config
>>> from sdfric_ros.core.simulator import simulate
>>> paper = load_config()                                  # Table 1 disk, Table 2 points
>>> run = simulate(paper.disk, paper.control(paper.point("D")), paper.initial, 5.0)
>>> est = estimate_envelope(run.t, run.x)
>>> str(est.envelope), round(est.r, 3), round(est.c, 4), round(est.friction(0.6), 4)   # fC = 0.0105
('linear', 1.0, 0.035, 0.0105)
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace
from typing import Iterable

import numpy as np

from sdfric_ros.core.contracts import Envelope
from sdfric_ros.core.extrema import (FLOOR, MIN_RELATIVE_ERROR, RestWindow, refine_extreme, refine_stop,
                                    rest_range, rest_span, rest_window, starts_in_motion)
from sdfric_ros.core.halfcycle_fit import GROWTH_FACTOR, LINEAR_BAND, fit_map, point_class
from sdfric_ros.core.halfcycles import (EnvelopeEstimate, _amplitudes, _band_entry, _buffer_window, _Extreme,
                                       _from_fit, _holds_run, _measured_about, _off_setpoint, _rest_error, _Run,
                                       _run_samples, _stop)
from sdfric_ros.core.noise import LatticeEstimator, NoiseEstimator
from sdfric_ros.core.oscillation_fit import refine_amplitudes

__all__ = ["LINEAR_BAND", "GROWTH_FACTOR", "K_SIGMA", "K_QUANTUM", "EnvelopeEstimate", "classify",
           "EnvelopeEstimator", "estimate_envelope"]

#: The automatic hysteresis is this many sigma-hat ...
K_SIGMA = 8.0
#: ... or this many encoder steps, whichever is larger (chosen by measurement: BENCHMARKS.md, "estimator").
K_QUANTUM = 3.0
#: Recent samples kept for the refinement of extrema and the start of a rest.
BUFFER = 4096
#: A velocity change this many times the run's largest so far (plus noise) is a jump: a new run.
JUMP_FACTOR = 10.0
#: A reversal short of the setpoint just before the rest is a creep within this many hysteresis widths of it.
CREEP_HYSTERESES = 10.0
#: Finished runs whose estimates are kept (the oldest are dropped beyond).
MAX_RUNS = 1000
classify = point_class  # the class of a (r, c) pair without intervals (theory)


class EnvelopeEstimator:
    """Online runs, rest, half-cycle amplitudes and the robust fit of A_{k+1} = r A_k - c.

    Parameters
    ----------
    setpoint : float
        The angle the amplitudes are measured from [rad] (checked against the data).
    hysteresis : float, optional
        A reversal counts once the angle has come back this far from the running extreme [rad];
        default: automatic (see the module docstring).
    rest_time : float
        A standstill (a window of samples spanning less than the hysteresis) this long is rest [s].
    noise : float, optional
        sigma-hat [rad] instead of estimating it.  0 declares the data noise-free (an exact simulation):
        the class is then the point estimate's, with no interval needed.

    Examples
    --------
    >>> est = EnvelopeEstimator()
    >>> for k in range(400):
    ...     t = k * 1e-3
    ...     est.update(t, 0.3 * 0.9 ** (t / 0.05) * np.cos(np.pi * t / 0.05))
    >>> e = est.estimate(); str(e.envelope), round(e.r, 2)
    ('convex', 0.9)
    """

    def __init__(self, setpoint: float = 0.0, hysteresis: float | None = None, rest_time: float = 0.05,
                 noise: float | None = None) -> None:
        self.setpoint = float(setpoint)
        self.fixed_hysteresis = None if hysteresis is None or hysteresis <= 0.0 else float(hysteresis)
        self.fixed_noise = None if noise is None or noise < 0.0 else float(noise)
        self.rest_time = float(rest_time)
        self.reset()

    def reset(self) -> None:
        """Forget everything (a new setpoint, a restart of the monitor)."""
        self.noise = NoiseEstimator()
        self.lattice = LatticeEstimator()
        self.n = 0  # samples taken (all runs)
        self.rejected = 0  # out of order, repeated or non-finite
        self._last_t = -math.inf
        self._buffer: deque[tuple[float, float, int]] = deque(maxlen=BUFFER)
        self._last_fit: tuple[tuple, object] | None = None  # (inputs, MapFit) of the last amplitude fit
        self._h: float | None = self.fixed_hysteresis
        self.finished: list[EnvelopeEstimate] = []
        self.n_runs = 0
        self._run = self._new_run(0.0)

    # -- hysteresis -------------------------------------------------------------------------------
    def noise_std(self) -> float | None:
        """The position noise in use: the given ``noise``, else sigma-hat.

        Returns
        -------
        float or None
            [rad]; None before the first noise window.
        """
        return self.fixed_noise if self.fixed_noise is not None else self.noise.sigma()

    def _auto_hysteresis(self) -> float | None:
        if self.fixed_hysteresis is not None:
            return self.fixed_hysteresis
        sigma = self.noise_std()
        if sigma is None:
            return None
        return max(K_SIGMA * sigma, K_QUANTUM * self.lattice.quantum(), FLOOR)

    def hysteresis(self) -> float | None:
        """The hysteresis in force.

        Returns
        -------
        float or None
            [rad]; None before the first noise window when automatic.
        """
        return self._h

    # -- feeding ----------------------------------------------------------------------------------
    def update(self, t: float, x: float) -> None:
        """Feed one sample; out-of-order, repeated or non-finite samples are ignored (counted in ``rejected``).

        Parameters
        ----------
        t : float
            Its time [s].
        x : float
            Its angle [rad].
        """
        self._feed(t, x)

    def update_many(self, t: Iterable[float], x: Iterable[float]) -> None:
        """Feed samples in order, as :meth:`update` one by one (the same result; lists are fastest).

        Parameters
        ----------
        t, x : iterable of float
            Times [s] and angles [rad].
        """
        feed = self._feed
        for ti, xi in zip(t, x):
            feed(ti, xi)

    def start_run(self) -> None:
        """End the current run (a reset known from outside the data); the next sample starts a new one."""
        if self._run.n:
            self._end_run("reset", 0.0, self.n)

    def _new_run(self, t0: float) -> _Run:
        run = _Run(self.n_runs, t0, self.n - 1 if self.n else 0)
        self.n_runs += 1
        return run

    def _end_run(self, reason: str, t: float, first_index: int | None = None) -> None:
        """Finish the current run; the next starts at ``t`` with ``first_index`` (default this sample)."""
        self._run.end = reason
        self.finished.append(self._estimate(self._run))
        if len(self.finished) > MAX_RUNS:
            del self.finished[0]
        self._run = self._new_run(t)
        self._run.first_index = self.n - 1 if first_index is None else first_index

    def _feed(self, t: float, x: float) -> None:
        t = float(t)
        x = float(x)
        if not t > self._last_t or not math.isfinite(x):
            self.rejected += 1
            return
        self._last_t = t
        index = self.n
        self.n += 1
        self.lattice.update(x)
        if self.noise.update(x) and self.fixed_hysteresis is None:
            self._h = self._auto_hysteresis()
        elif self._h is None and self.fixed_noise is not None:
            self._h = self._auto_hysteresis()
        self._buffer.append((t, x, index))
        run = self._run
        if run.n == 0:
            run.t0 = t
        # a jump of the velocity no motion can make: a reset in motion -> a new run from this sample
        if run.n >= 1 and not run.at_rest:
            t1, x1, _ = self._buffer[-2]
            v = (x - x1) / (t - t1)
            if run.v_prev is not None:
                dv = abs(v - run.v_prev)
                if run.started and run.n >= 8 and dv > JUMP_FACTOR * run.dv_max + 40.0 * self._h / (t - t1):
                    self._end_run("jump", t)
                    run = self._run
                    v = None
                else:
                    run.dv_max = max(run.dv_max, dv)
            run.v_prev = v
        if run.at_rest:
            if abs(x - run.centre) <= run.exit:
                run.rest_n += 1
                run.n += 1
                return
            self._end_run("moved", t)  # the disk moves again after a rest: a new run
            run = self._run
        run.n += 1
        if x < run.x_min:
            run.x_min = x
        if x > run.x_max:
            run.x_max = x
        if not run.started:
            run.pending.append((t, x, index))
            if self._h is None:
                return
            run.started = True
            pending, run.pending = run.pending, []
            for ts, xs, ks in pending:
                self._zigzag(run, ts, xs, ks)
                self._check_rest(run, ts, xs)
                if run.at_rest:  # at rest already within the first window (a tiny motion)
                    return
        else:
            self._zigzag(run, t, x, index)
            self._check_rest(run, t, x)

    def _zigzag(self, run: _Run, t: float, x: float, index: int) -> None:
        h = self._h
        e = _Extreme(t, x, index, 0)
        if run.direction >= 0:
            if run.hi is None or x > run.hi.x:
                run.hi = e
            if x < run.hi.x - h:
                self._confirm(run, run.hi, +1)
                run.direction = -1
                run.lo = e
                return
        if run.direction <= 0:
            if run.lo is None or x < run.lo.x:
                run.lo = e
            if x > run.lo.x + h:
                self._confirm(run, run.lo, -1)
                run.direction = 1
                run.hi = e

    def _confirm(self, run: _Run, ext: _Extreme, kind: int) -> None:
        if len(run.extrema) == 1:
            self._check_start(run, ext.x, ext.index)
        if not run.extrema:
            run.first_extreme = ext.index
        swing = abs(ext.x - run.extrema[-1][1]) if run.extrema else math.inf
        t_peak, x_peak, error = refine_extreme(self._buffer, ext.t, ext.x, ext.index, kind, self._h or 0.0,
                                               self.lattice.quantum(), swing, run.first_index)
        run.extrema.append((t_peak, x_peak))
        run.kinds.append(kind)
        run.errors.append(error)

    def _check_start(self, run: _Run, x_next: float, end_index: int | None = None) -> None:
        """A first extremum at the run's first sample (no sample before it: a reversal not seen from both
        sides) is dropped where the data began mid-swing; the next reversal is then the first amplitude.

        Where the next extremum is one sample on (too few samples for a parabola) the data began mid-swing
        when that swing went away from the setpoint: from rest, the loop pulls the disk towards it.
        """
        checked, run.start_checked = run.start_checked, True
        if checked or run.first_extreme != run.first_index:
            return
        d_first, d_next = run.extrema[0][1] - self.setpoint, x_next - self.setpoint
        if end_index is not None and end_index - run.first_index <= 1:
            moving = d_first * d_next > 0.0 and abs(d_next) > abs(d_first)
        else:
            moving = starts_in_motion(self._buffer, run.first_index, self._h or 0.0, abs(d_next - d_first), end_index)
        if moving:
            del run.extrema[0], run.kinds[0], run.errors[0]

    def _check_rest(self, run: _Run, t: float, x: float) -> None:
        """Sliding window of :func:`rest_span`: spanning less than :func:`rest_range` -> at rest from its start."""
        hi, lo = run.win_max, run.win_min
        while hi and hi[-1][1] <= x:
            hi.pop()
        hi.append((t, x))
        while lo and lo[-1][1] >= x:
            lo.pop()
        lo.append((t, x))
        span = rest_span(self.rest_time, run.extrema, t, run.t0)
        start = t - span
        while hi[0][0] < start:
            hi.popleft()
        while lo[0][0] < start:
            lo.popleft()
        # the noise's range widens an automatic hysteresis off a lattice (an encoder's counts are bounded)
        noise = None if self.fixed_hysteresis is not None or self.lattice.quantum() > 0.0 else self.noise_std()
        if t - run.t0 < span or self._h is None or hi[0][1] - lo[0][1] > rest_range(self._h, noise, BUFFER):
            return
        times, window = _buffer_window(self._buffer, start, t, run.first_index)
        value_range = float(window.max() - window.min()) if window.size >= 6 else math.inf  # deques lag a grown span
        if value_range > rest_range(self._h, noise, window.size):
            return
        quantum = self.lattice.quantum()
        rest = rest_window(times, window, quantum, value_range)
        if rest is None:
            return
        centre, band = rest.centre, rest.band
        t_rest = _band_entry(self._buffer, t, run.first_index, centre, band)
        run.at_rest = True
        run.centre, run.rest_scale, run.band, run.t_rest = centre, rest.scale, band, t_rest
        run.exit = max(self._h, 10.0 * rest.scale, 3.0 * quantum, band)
        self._last_extremum(run, rest, quantum, window.size)
        before = [e for e in run.extrema if e[0] < t_rest]  # the reported stop: where the approach ends (a slow
        if before:  # one enters the band early), fitted from the last reversal before the band
            times, xs = _buffer_window(self._buffer, before[-1][0], t, run.first_index)
            run.t_stop = refine_stop(times, xs, t_rest, centre, max(rest.scale, quantum / math.sqrt(12.0)),
                                     abs(before[-1][1] - centre))
        run.samples = _run_samples(self._buffer, run, _stop(run))

    def _last_extremum(self, run: _Run, rest: RestWindow, quantum: float, n_window: int) -> None:
        """At the start of a rest: which reversal ends the run, and how uncertain the last amplitude is.

        A reversal confirmed inside the rest band is the last (tiny) half-cycle, at the noise: it is kept and
        is the last one (later ones there were noise).  Else the rest position (the robust centre), after the
        running extreme when that stands clear of the band (a half-cycle smaller than the hysteresis).
        Either way the last amplitude is uncertain by how far that reversal lies from the rest position.
        """
        if len(run.extrema) == 1:
            self._check_start(run, rest.centre)
        inside = [k for k, (te, _) in enumerate(run.extrema) if te >= run.t_rest]
        run.final = None
        run.final_spread = 0.0
        if inside:
            del run.extrema[inside[0] + 1:]
            del run.kinds[inside[0] + 1:]
            del run.errors[inside[0] + 1:]
            run.final_spread = abs(run.extrema[-1][1] - rest.centre)  # the reversal, or noise about the rest
            return
        pending = run.hi if run.direction > 0 else run.lo if run.direction < 0 else None
        run.final = (run.t_rest, rest.centre)
        run.final_error = _rest_error(rest.scale, quantum, n_window, MIN_RELATIVE_ERROR)
        if pending is not None and run.extrema and pending.t <= run.t_rest:
            gap = max(5.0 * rest.scale, 2.0 * quantum, 2.0 * rest.band)
            offset = run.direction * (pending.x - rest.centre)
            if offset > gap:
                self._confirm(run, pending, run.direction)
            elif offset > 0.0:
                run.final_spread = offset  # a creep back from the reversal within the noise, or none

    # -- reading ----------------------------------------------------------------------------------
    def estimate(self) -> EnvelopeEstimate:
        """The estimate of the current run (the last one).

        Returns
        -------
        EnvelopeEstimate
        """
        return self._estimate(self._run)

    def runs(self) -> list[EnvelopeEstimate]:
        """Every run's estimate.

        Returns
        -------
        list of EnvelopeEstimate
            The finished runs (at most :data:`MAX_RUNS`, the oldest dropped first), then the current one.
        """
        return [*self.finished, self.estimate()]

    def _estimate(self, run: _Run) -> EnvelopeEstimate:
        extrema = list(run.extrema)
        kinds = list(run.kinds)
        final = run.at_rest and bool(extrema) and run.final is not None  # the rest position ends the last half-cycle
        if final:
            extrema.append(run.final)
            kinds.append(-kinds[-1])
        sigma = self.noise_std()
        quantum = self.lattice.quantum()
        # the centre from the reversals alone (a rest point anywhere in the stick band is no extremum of the
        # oscillation: with a wide band and few half-cycles it would pull the centre off)
        setpoint, estimated, warnings = _measured_about(list(run.extrema), self.setpoint, self._h or 0.0)
        amplitudes, times = _amplitudes(extrema, kinds, setpoint)
        spread, creep, h = run.final_spread, 0.0, self._h or 0.0
        if final and len(amplitudes) >= 2 and amplitudes[-2] <= 0.0:
            # the last reversal did not cross the setpoint: the disk stuck there for good (no torque the stick
            # band allows restarts it), so the rest position ends no further half-cycle -- a creep of the noise
            # confirmed as that reversal just before the rest
            del amplitudes[-1], times[-1]
            creep = abs(run.extrema[-1][1] - run.centre)
            final, spread = False, max(spread, creep)
        off = None if estimated is not None or not extrema else \
            _off_setpoint(amplitudes, extrema, final, h, creep <= CREEP_HYSTERESES * h, self.setpoint)
        warnings += [off] if off else []  # no centre to measure about, and the motion is not about the setpoint
        t0 = run.t0
        common = dict(amplitudes=tuple(amplitudes), amplitude_times=tuple(t - t0 for t in times),
                      t_rest=None if run.t_rest is None else (run.t_rest if run.t_stop is None else run.t_stop) - t0,
                      x_rest=run.centre if run.at_rest else None, n_samples=run.n, noise_std=sigma,
                      quantum=quantum, hysteresis=self._h, setpoint=setpoint, setpoint_estimated=estimated,
                      warnings=tuple(warnings), run=run.index, t_start=t0, end=run.end)
        if len(amplitudes) < 3:
            moved = run.n > 0 and run.x_max - run.x_min > h
            return EnvelopeEstimate(Envelope.TOO_FEW_CYCLES if moved else Envelope.REST, **common)
        a = np.asarray(amplitudes)
        amplitude_std = max(sigma or 0.0, quantum / math.sqrt(12.0))
        relative = np.ones(a.size)
        if amplitude_std > 0.0:  # exact data: equal weights
            relative[:len(run.errors)] = run.errors[:a.size]
            if final:
                relative[-1] = run.final_error
        if run.at_rest and spread > 0.0 and amplitude_std > 0.0:
            relative[-1] = math.hypot(relative[-1], spread / amplitude_std)
        # the reversals are refitted from the run's samples (kept at rest: a long rest empties the ring)
        held = run.samples is not None if run.at_rest else _holds_run(self._buffer, run)
        key = (a.tobytes(), relative.tobytes(), amplitude_std, quantum, sigma, held)
        if self._last_fit is not None and self._last_fit[0] == key:  # the same fit (diagnostics ask often)
            fit = self._last_fit[1]
        else:
            fit = fit_map(a, amplitude_std=amplitude_std, relative_std=relative)
            samples = run.samples if run.at_rest else _run_samples(self._buffer, run, extrema[-1][0])
            refined = None if samples is None else refine_amplitudes(
                *samples, extrema[:a.size], kinds[:a.size], fit, relative, setpoint=setpoint, stop=_stop(run),
                quantum=quantum, noise=sigma or 0.0, amplitude_std=amplitude_std)
            fit = fit if refined is None else refined[2]
            self._last_fit = (key, fit)
        common["amplitudes"] = tuple(fit.amplitudes.tolist())
        # noise-free data (noise=0: an exact simulation) leave no doubt: the point estimate's class is the class
        estimate = _from_fit(fit, common, exact=self.fixed_noise == 0.0)
        return replace(estimate, envelope=Envelope.UNDECIDED) if off else estimate


def estimate_envelope(t: np.ndarray, x: np.ndarray, *, setpoint: float = 0.0, hysteresis: float | None = None,
                      rest_time: float = 0.05, noise: float | None = None) -> EnvelopeEstimate:
    """The batch form: :class:`EnvelopeEstimator` run over arrays; the estimate of the last run.

    Parameters
    ----------
    t, x : array_like
        Times [s] (increasing; repeated or older stamps are ignored) and angles [rad].
    setpoint : float
        The angle the amplitudes are measured from [rad].
    hysteresis : float, optional
        Reversal hysteresis [rad]; default automatic.
    rest_time : float
        A standstill this long is at rest [s].
    noise : float, optional
        sigma-hat [rad] instead of estimating it.

    Returns
    -------
    EnvelopeEstimate
    """
    est = EnvelopeEstimator(setpoint=setpoint, hysteresis=hysteresis, rest_time=rest_time, noise=noise)
    est.update_many(np.asarray(t, dtype=float).tolist(), np.asarray(x, dtype=float).tolist())
    return est.estimate()
