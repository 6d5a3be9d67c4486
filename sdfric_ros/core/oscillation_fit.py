"""The extrema of a whole run fitted at once, with one damped oscillation shared by every half-cycle.

On an encoder lattice a reversal's own samples leave its angle uncertain by a good part of a count: near
the peak the disk moves less than a count per sample, so several samples read the same count.  Under white
noise a parabola through the few samples near the peak (:func:`~sdfric_ros.core.extrema.refine_extreme`)
has the same weakness: its vertex is a ratio of noisy coefficients, and the small late half-cycles give it
few samples.  The other samples of the half-cycles on either side hold the rest of the information, once
their shape is known: a
disk with viscous damping and Coulomb friction under (nearly continuous) position feedback leaves every
reversal ``k`` at rest at ``(t_k, X_k)`` and moves as

    x(t) = o + (X_k - o) exp(-sigma u) (cos(omega u) + (sigma / omega) sin(omega u)),   u = t - t_k,

about the offset ``o = centre - kappa_k Delta`` before the reversal and ``o = centre + kappa_k Delta``
after it (``kappa_k = +1`` at a maximum, ``-1`` at a minimum; Delta = fC/kp, the stick band).  The
frequency ``omega`` and the centre are shared by the run and fitted with every ``(X_k, t_k)``; the decay
``sigma`` and ``Delta`` come from the half-cycle map ``A_{k+1} = r A_k - c`` (``r = exp(-sigma pi /
omega)``, ``Delta = c / (1 + r)``), which the caller fits to the refined amplitudes in turn.  A run that
ends at rest stays at its last reversal (``x = X_k`` after it).

Each sample belongs to the reversal nearest it (the half-cycles are split at their middles), so every
sample enters once; the run's first extremum (a start from rest) has samples after it only.  The normal
equations are an arrow (two shared parameters, two per reversal): Levenberg-Marquardt on their Schur
complement costs O(samples) per step.  The model is the continuous loop: a sampled loop whose period is a
good part of the oscillation's departs from it, which the caller detects from :attr:`ExtremaFit.residual_std`.

Examples
--------
>>> t = np.arange(0.0, 0.3, 1e-3)
>>> omega, delta = 2 * np.pi * 10, 0.01
>>> x = np.empty_like(t); X, o, tk = 0.2, delta, 0.0
>>> for k in range(6):
...     u = t - tk
...     x[u >= 0] = (o + (X - o) * np.cos(omega * u))[u >= 0]
...     X, o, tk = 2 * o - X, -o, tk + np.pi / omega
>>> start = [0.201, -0.181, 0.159, -0.141, 0.121, -0.099]          # from a 1 mrad lattice
>>> fit = fit_extrema(t, np.round(x / 1e-3) * 1e-3, np.arange(6) * 0.051, start, [1, -1, 1, -1, 1, -1],
...                   centre=0.0, decay=0.0, offset=delta)
>>> [round(float(v), 3) for v in fit.values], bool(np.all(fit.std < 1.1e-4))
([0.2, -0.18, 0.16, -0.14, 0.12, -0.1], True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from sdfric_ros.core.halfcycle_fit import MapFit, fit_map

__all__ = ["MISFIT", "NOISE_MISFIT", "ROUNDS", "MAX_SHIFT", "ExtremaFit", "fit_extrema", "refine_amplitudes"]

#: The rms departure of the model from the data (beyond the lattice's q/sqrt(12) and the noise), in counts,
#: above which the joint fit is not used (a sampled loop whose period is a good part of the oscillation's).
#: Chosen by measurement (0, 0.1, 0.15, 0.25, 0.5, none; 150 random disks x 4 encoders, 40 paper-point cells):
#: 0.5 and none gave the most right classes and the smallest errors of r (a flicker the noise estimate misses
#: is then no misfit: 2^12 with 0.3 counts, 140 of 150 right against 136 at 0.1-0.25); 0.5 keeps a bound.
MISFIT = 0.5
#: Off a lattice: the rms departure of the model from the data beyond the noise sigma-hat, in sigma-hats, above
#: which the joint fit is not used (sigma-hat, a low quantile of window scales, runs 0.75-0.95 of sigma, so a
#: model that fits leaves residuals of 1.05-1.33 sigma-hat; the continuous model's departure from a sampled loop
#: left 1.5-24 where it dominated the noise, at sigma <= 1e-5 rad at A, C, E, B).  Chosen by measurement (0.5,
#: 1, 2, none; 25 paper-point cells x 20 seeds, 100 random disks x 3 noise levels): none covered fC in 89 % of
#: the paper-point fits (B at sigma 1e-5: 32 %), 0.5 in 94 %, 1 and 2 in 95 %; 1 keeps the margin.
NOISE_MISFIT = 1.0
#: Rounds of (joint fit with decay and offset from the map, map fit of its amplitudes).
ROUNDS = 3
#: A refined reversal this many counts from its first estimate (plus three noise sigmas) is a failed fit.
MAX_SHIFT = 1.5
_LAMBDA0 = 1e-3


@dataclass(frozen=True)
class ExtremaFit:
    """The reversals of a run fitted jointly (:func:`fit_extrema`)."""

    values: np.ndarray  # X_k [rad]
    times: np.ndarray  # t_k [s]
    std: np.ndarray  # the standard error of each X_k [rad] (from the residual scatter)
    frequency: float  # omega [rad/s]
    centre: float  # [rad]
    residual_std: float  # rms of the residuals [rad]
    n_samples: int


class _Model:
    """The residuals and the Jacobian's blocks of one parameter vector (omega, centre, X_k..., t_k...)."""

    def __init__(self, t: np.ndarray, x: np.ndarray, owner: np.ndarray, kinds: np.ndarray, decay: float,
                 offset: float, stuck_after: int | None) -> None:
        self.t, self.x, self.owner, self.kinds = t, x, owner, kinds
        self.decay, self.offset = decay, offset
        self.last = owner == stuck_after if stuck_after is not None else np.zeros(t.size, bool)

    def evaluate(self, omega: float, centre: float, values: np.ndarray, times: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(residuals, J_shared n x 2, J_own n x 2)``: d/d(omega, centre) and d/d(X_k, t_k) of the owner."""
        s, k = self.decay, self.owner
        X = values[k]
        u = self.t - times[k]
        o = centre + np.where(u < 0.0, -1.0, 1.0) * self.kinds[k] * self.offset
        stuck = self.last & (u > 0.0)
        u = np.where(stuck, 0.0, u)
        e = np.exp(-s * u)
        cw, sw = np.cos(omega * u), np.sin(omega * u)
        g = e * (cw + (s / omega) * sw)
        amplitude = X - o
        residual = o + amplitude * g - self.x
        shared = np.empty((u.size, 2))
        shared[:, 0] = amplitude * e * (-u * sw - (s / omega ** 2) * sw + (s / omega) * u * cw)
        shared[:, 1] = 1.0 - g
        own = np.empty((u.size, 2))
        own[:, 0] = g
        own[:, 1] = amplitude * e * sw * (omega * omega + s * s) / omega
        return residual, shared, own


def _blocks(shared: np.ndarray, own: np.ndarray, residual: np.ndarray, owner: np.ndarray, n_own: int):
    """The arrow normal equations: A (2x2), B (K x 2 x 2: own x shared), D (K x 2 x 2), a (2), b (K x 2)."""
    A = shared.T @ shared
    a = -shared.T @ residual
    B = np.zeros((n_own, 2, 2))
    D = np.zeros((n_own, 2, 2))
    b = np.zeros((n_own, 2))
    for i in range(2):
        b[:, i] = -np.bincount(owner, own[:, i] * residual, n_own)
        for j in range(2):
            B[:, i, j] = np.bincount(owner, own[:, i] * shared[:, j], n_own)
            D[:, i, j] = np.bincount(owner, own[:, i] * own[:, j], n_own)
    return A, B, D, a, b


def _solve(A, B, D, a, b, lam: float):
    """The damped step (shared, own) of the arrow system, and the inverses for the covariance."""
    Ad = A + lam * np.diag(np.diag(A))
    Dd = D + lam * np.einsum("kij,ij->kij", D, np.eye(2))
    Dinv = np.linalg.inv(Dd)
    BtDinv = np.einsum("kji,kjl->kil", B, Dinv)  # B_k^T D_k^-1: K x 2 (shared) x 2 (own)
    S = Ad - np.einsum("kil,klj->ij", BtDinv, B)
    rhs = a - np.einsum("kil,kl->i", BtDinv, b)
    d_shared = np.linalg.solve(S, rhs)
    d_own = np.einsum("kij,kj->ki", Dinv, b - np.einsum("kij,j->ki", B, d_shared))
    return d_shared, d_own, Dinv, BtDinv, S


def _windows(t: np.ndarray, times: np.ndarray, end: float) -> tuple[np.ndarray, np.ndarray]:
    """The samples from the first extremum to ``end`` and the extremum each belongs to (the nearest)."""
    keep = (t >= times[0]) & (t <= end)
    middles = 0.5 * (times[:-1] + times[1:])
    return keep, np.searchsorted(middles, t[keep])


def fit_extrema(t: np.ndarray, x: np.ndarray, extrema_times: Sequence[float], extrema_values: Sequence[float],
                kinds: Sequence[int], *, centre: float, decay: float, offset: float, stop: float | None = None,
                end: float | None = None, iterations: int = 30) -> ExtremaFit | None:
    """Fit every reversal of a run at once (see the module docstring).

    Parameters
    ----------
    t, x : array_like
        The run's samples [s], [rad], increasing in time.
    extrema_times, extrema_values : sequence of float
        The reversals as first estimated (at least four): the start values of the fit, and the split of the
        samples between them.
    kinds : sequence of int
        +1 at a maximum, -1 at a minimum.
    centre : float
        The centre of the oscillation to start from [rad].
    decay : float
        sigma [1/s] (negative where the envelope grows).
    offset : float
        Delta, the offset of the centre while sliding [rad].
    stop : float, optional
        The run came to rest at its last reversal, at about this time [s]: the samples up to it are used and
        the disk stays at ``X`` after the reversal.
    end : float, optional
        Without ``stop``: where the samples end [s] (default the last reversal; they must not reach the next).
    iterations : int
        The most Levenberg-Marquardt steps.

    Returns
    -------
    ExtremaFit or None
        None where there are too few samples or the normal equations are singular.
    """
    times0 = np.asarray(extrema_times, float)
    n_own = times0.size
    if n_own < 4:
        return None
    t, x = np.asarray(t, float), np.asarray(x, float)
    last = times0[-1] if end is None else max(float(end), times0[-1])
    keep, owner = _windows(t, times0, last if stop is None else max(stop, times0[-1]))
    if int(keep.sum()) < 3 * n_own + 2 or np.bincount(owner, minlength=n_own).min() < 2:
        return None
    half = float(np.mean(np.diff(times0)))
    if not half > 0.0:
        return None
    model = _Model(t[keep], x[keep], owner, np.asarray(kinds, float), float(decay), float(offset),
                   n_own - 1 if stop is not None else None)
    with np.errstate(all="ignore"):
        return _levenberg_marquardt(model, math.pi / half, float(centre), np.asarray(extrema_values, float),
                                    times0.copy(), iterations)


def _levenberg_marquardt(model: _Model, omega: float, centre: float, values: np.ndarray, times: np.ndarray,
                         iterations: int) -> ExtremaFit | None:
    residual, shared, own = model.evaluate(omega, centre, values, times)
    cost, lam = float(residual @ residual), _LAMBDA0
    n_own = values.size
    try:
        for _ in range(iterations):
            A, B, D, a, b = _blocks(shared, own, residual, model.owner, n_own)
            d_shared, d_own, *_ = _solve(A, B, D, a, b, lam)
            trial = (omega + d_shared[0], centre + d_shared[1], values + d_own[:, 0], times + d_own[:, 1])
            r_trial, s_trial, o_trial = model.evaluate(*trial)
            c_trial = float(r_trial @ r_trial)
            if np.isfinite(c_trial) and c_trial <= cost and trial[0] > 0.0:
                done = cost - c_trial <= 1e-12 * cost
                (omega, centre, values, times), residual, shared, own = trial, r_trial, s_trial, o_trial
                cost, lam = c_trial, max(lam / 10.0, 1e-12)
                if done:
                    break
            else:
                lam *= 10.0
                if lam > 1e8:
                    break
        A, B, D, a, b = _blocks(shared, own, residual, model.owner, n_own)
        _, _, Dinv, BtDinv, S = _solve(A, B, D, a, b, 0.0)
        Sinv = np.linalg.inv(S)
    except np.linalg.LinAlgError:
        return None
    # var(X_k): the (X, X) element of D_k^-1 + D_k^-1 B_k S^-1 B_k^T D_k^-1, times the residual variance
    DinvB = np.transpose(BtDinv, (0, 2, 1))  # D_k^-1 B_k: K x 2 (own) x 2 (shared)
    var = Dinv[:, 0, 0] + np.einsum("ki,ij,kj->k", DinvB[:, 0, :], Sinv, DinvB[:, 0, :])
    n = model.t.size
    dof = n - 2 - 2 * n_own
    s2 = cost / dof if dof > 0 else math.inf
    if not (np.all(np.isfinite(values)) and np.all(var > 0.0) and math.isfinite(s2)):
        return None
    return ExtremaFit(values, times, np.sqrt(var * s2), float(omega), float(centre), math.sqrt(cost / n), n)


def refine_amplitudes(t: np.ndarray, x: np.ndarray, extrema: Sequence[tuple[float, float]], kinds: Sequence[int],
                      fit: MapFit, relative_std: np.ndarray, *, setpoint: float, stop: float | None, quantum: float,
                      noise: float, amplitude_std: float) -> tuple[np.ndarray, np.ndarray, MapFit] | None:
    """The half-cycle amplitudes of a run on an encoder lattice or under white noise, from :func:`fit_extrema`.

    :data:`ROUNDS` rounds: the joint fit with sigma and Delta from the map fit (first ``fit``, then the fit of
    the previous round's amplitudes), and the map fit of its amplitudes, weighted by their standard errors.  A
    moving run's last reversal (samples on one side only) keeps its first estimate, and so does the stop of a
    run at rest where the whole-run fit does not hold it (a last half-cycle too small to be seen).

    Parameters
    ----------
    t, x : array_like
        The run's samples [s], [rad].
    extrema : sequence of (float, float)
        ``(t_k, x_k)`` of the reversals as first estimated, the run's start first.
    kinds : sequence of int
        +1 at a maximum, -1 at a minimum.
    fit : MapFit
        The map fit of the first estimates' amplitudes.
    relative_std : array_like
        The first estimates' errors relative to ``amplitude_std`` (for a reversal that keeps its first estimate).
    setpoint : float
        The angle the amplitudes are measured from [rad].
    stop : float, optional
        The run rests at its last reversal from about this time [s] (None: still moving).
    quantum, noise : float
        The encoder's count and the position noise sigma-hat [rad].
    amplitude_std : float
        One amplitude's error for the map fit's scale [rad].

    Returns
    -------
    (amplitudes, relative_std, MapFit) or None
        The amplitudes, their errors relative to ``amplitude_std`` and their map fit; None for exact data
        (neither a lattice nor noise), below four refitted reversals, or where the model does not fit the data
        (:data:`MISFIT` on a lattice, :data:`NOISE_MISFIT` off it, :data:`MAX_SHIFT`): the first estimates
        stand.
    """
    if not (quantum > 0.0 or noise > 0.0) or not amplitude_std > 0.0:
        return None
    times = np.array([e[0] for e in extrema])
    first = np.array([e[1] for e in extrema])
    args = (t, x, times, first, np.asarray(kinds, float), fit, np.asarray(relative_std, float), setpoint, quantum,
            noise, amplitude_std)
    refined = _rounds(*args, times.size if stop is not None else times.size - 1, stop)
    if refined is None and stop is not None:
        refined = _rounds(*args, times.size - 1, None)
    return refined


def _rounds(t, x, times, first, kinds, fit: MapFit, relative_std, setpoint: float, quantum: float, noise: float,
            amplitude_std: float, n_fit: int, stop: float | None) -> tuple[np.ndarray, np.ndarray, MapFit] | None:
    """:func:`refine_amplitudes` with the first ``n_fit`` reversals refitted (all of them with ``stop``)."""
    if n_fit < 4:
        return None
    sign = (1.0 if first[0] >= setpoint else -1.0) * kinds[0] * kinds
    end = None if n_fit == times.size else 0.5 * (times[n_fit - 1] + times[n_fit])
    omega, centre = math.pi / float(np.mean(np.diff(times[:n_fit]))), setpoint
    expected = quantum ** 2 / 12.0 + noise ** 2
    allowed = (MISFIT * quantum) ** 2 if quantum > 0.0 else (NOISE_MISFIT * noise) ** 2
    values, relative = first.copy(), relative_std.copy()
    for _ in range(ROUNDS):
        if not (fit.r > 0.0 and math.isfinite(fit.r) and math.isfinite(fit.c)):
            return None
        joint = fit_extrema(t, x, times[:n_fit], first[:n_fit], kinds[:n_fit], centre=centre, end=end,
                            decay=-math.log(fit.r) * omega / math.pi, offset=fit.c / (1.0 + fit.r), stop=stop)
        if joint is None or joint.residual_std ** 2 - expected > allowed or \
                float(np.max(np.abs(joint.values - first[:n_fit]))) > MAX_SHIFT * quantum + 3.0 * noise:
            return None
        omega, centre = joint.frequency, joint.centre
        values[:n_fit], relative[:n_fit] = joint.values, joint.std / amplitude_std
        amplitudes = sign * (values - setpoint)
        fit = fit_map(amplitudes, amplitude_std=amplitude_std, relative_std=relative)
    return amplitudes, relative, fit
