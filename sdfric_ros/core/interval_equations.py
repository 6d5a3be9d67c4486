"""The chunk equations of Eq. 1 and the readings of the torque between samples (:mod:`identification`'s algebra).

Integrated over consecutive intervals of one slip (a *chunk*: no reversal or stick inside), Eq. 1 is linear in
m, b, fC: ``m dv + b dx + fC s T = integral of u``.  The integral needs the torque between two samples, which
the samples' ``effort`` gives only under a convention (:data:`CONVENTIONS`): each reading makes its own
equations (:class:`ChunkEquations`), and :func:`consistent_readings` says which of them the data fit.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy import stats

__all__ = ["ChunkEquations", "CONVENTIONS", "CHUNK", "MIN_INTERVALS", "consistent_readings"]

#: Usable chunk equations needed for an identification: three unknowns and three degrees of freedom (the t
#: quantile, 3.18, widens the intervals of a short run).  Measured on 100 random disks x 3 seeds x 3 torque
#: readings (position noise 1e-5 rad, velocity noise 1e-2 rad/s; and 1e-4, 1e-1): a floor of 20 left 17-36 of
#: every 100 unidentified (at rest within 0.3 s); with 6, 96-100 are, m, b and fC inside their intervals for
#: 93-100 % of them (with 20: 93-100 %).
MIN_INTERVALS = 6
#: Intervals between samples summed into one equation (the velocity noise enters at a chunk's ends only).
CHUNK = 16

#: How the applied torque between two samples is read from the ``effort`` of the two.
CONVENTIONS = {
    "held": "the effort at a sample is held until the next one (ros2_control's state, torque changes at samples)",
    "interval": "the effort at a sample was applied over the interval that ended at it (this package's plant)",
    "equal": "only intervals whose two efforts agree (both readings agree: fewer equations)",
    "mean": "the mean of the two efforts (a torque that changes between samples, or faster than they come)",
}


class ChunkEquations:
    """Normal equations of the chunk equations under one reading of the torque between samples.

    Each chunk is one equation ``m dv + b dx + fC s T = integral of u``, not divided by T: its noise (the
    velocity's at the chunk's two ends) is the same for a chunk of any length, so the residual variances of
    two readings compare whatever lengths their chunks have (divided by T, the 'equal' reading's short chunks
    -- cut at every change of the torque -- looked ten times noisier than they are, and a reading 0.3 % off in
    m was picked over the exact one).  A full chunk's successor starts at its last sample: the two share that
    sample's noise, their residuals correlate by -1/2, and the covariance takes it in (``(AtA)^-1 A^T Sigma A
    (AtA)^-1``; taken as independent, m's interval held the truth at point A in 18 of 20 draws).  The 'mean' reading, wrong
    wherever the torque changed inside an interval at an instant the samples do not show, carries that error
    as a variance, ``(|u1 - u0| dt)^2 / 12`` (the integral lies between the two efforts' over the interval),
    propagated to the parameters beside the residuals' scatter.
    """

    def __init__(self) -> None:
        # the sums of the normal equations as floats (a closed chunk adds a few products: numpy's small-array
        # calls would cost more than the products): AtA's upper triangle 00 01 02 11 12 22, Aty, yty, then
        # the reading's error variance weighted like AtA (00 01 02 11 12 22), then the sum of a_p a^T + a a_p^T
        # over chunks a that follow a full chunk a_p at its last sample (00 01 02 11 12 22)
        self.sums = [0.0] * 22
        self.n = 0
        self.chunk: list[float] | None = None  # [dv, dx, s dt, integral of u, intervals, reading variance]
        self._full: tuple[float, float, float] | None = None  # the regressors of a full chunk just closed
        self._previous: tuple[float, float, float] | None = None  # those of the open chunk's predecessor

    @property
    def AtA(self) -> np.ndarray:
        return _symmetric(self.sums[0:6])

    @property
    def Aty(self) -> np.ndarray:
        return np.array(self.sums[6:9])

    @property
    def yty(self) -> float:
        return self.sums[9]

    def state(self) -> tuple:
        """The accumulated state, to put back with :meth:`restore` after a trial :meth:`close`.

        Returns
        -------
        tuple
            Copies of the sums and the open chunk, the count and the chunks that share a sample.
        """
        return list(self.sums), self.n, self.chunk and list(self.chunk), self._full, self._previous

    def restore(self, state: tuple) -> None:
        """Put back a :meth:`state`.

        Parameters
        ----------
        state : tuple
            From :meth:`state`.
        """
        self.sums, self.n, self.chunk, self._full, self._previous = state

    def add_interval(self, dv: float, dx: float, sdt: float, torque: float | None, dt: float,
                     reading_variance: float = 0.0) -> None:
        """Add one interval of a slip to the open chunk (a full chunk is closed: the next starts at its end).

        Parameters
        ----------
        dv, dx : float
            The velocity's and the position's change over the interval.
        sdt : float
            The interval's length with the velocity's sign.
        torque : float or None
            The torque over the interval under this reading; None (unknown) closes the chunk instead.
        dt : float
            The interval's length [s].
        reading_variance : float
            The variance of this reading's torque integral over the interval (0: exact).
        """
        if torque is None:
            self.close()
            return
        c = self.chunk
        if c is None:
            self.chunk = [dv, dx, sdt, torque * dt, 1.0, reading_variance]
            self._previous, self._full = self._full, None  # this chunk starts where a full one ended (or not)
        else:
            c[0] += dv
            c[1] += dx
            c[2] += sdt
            c[3] += torque * dt
            c[4] += 1.0
            c[5] += reading_variance
        if self.chunk[4] >= CHUNK:
            c = self.chunk
            self.close()
            self._full = (c[0], c[1], c[2])

    def close(self) -> None:
        """End the open chunk (a reversal, a stick, an unknown torque): its equation joins the sums."""
        c, self.chunk = self.chunk, None
        previous, self._previous, self._full = self._previous, None, None
        if c is None:
            return
        r0, r1, r2, y, var = c[0], c[1], c[2], c[3], c[5]
        s = self.sums
        s[0] += r0 * r0
        s[1] += r0 * r1
        s[2] += r0 * r2
        s[3] += r1 * r1
        s[4] += r1 * r2
        s[5] += r2 * r2
        s[6] += r0 * y
        s[7] += r1 * y
        s[8] += r2 * y
        s[9] += y * y
        if var:
            s[10] += var * r0 * r0
            s[11] += var * r0 * r1
            s[12] += var * r0 * r2
            s[13] += var * r1 * r1
            s[14] += var * r1 * r2
            s[15] += var * r2 * r2
        if previous is not None:
            p0, p1, p2 = previous
            s[16] += 2.0 * p0 * r0
            s[17] += p0 * r1 + p1 * r0
            s[18] += p0 * r2 + p2 * r0
            s[19] += 2.0 * p1 * r1
            s[20] += p1 * r2 + p2 * r1
            s[21] += 2.0 * p2 * r2
        self.n += 1

    def solve(self, velocity_std: float = 0.0) -> tuple[np.ndarray, np.ndarray, float] | None:
        """Least squares of the chunk equations so far.

        Each chunk's dv carries the noise of its two ends, whose variance ``2 velocity_std^2`` adds to the
        sum of the dv squared and would shrink m by that fraction (errors in variables: short chunks, where
        the torque changes every interval or two, lost up to 12 % of m on a slow disk); it is taken out of
        the normal equations (the method-of-moments correction).

        Parameters
        ----------
        velocity_std : float
            The velocity's noise [rad/s] (0: none taken out).

        Returns
        -------
        tuple or None
            ``(theta, covariance, residual variance)``: theta = (m, b, fC), its covariance from the residuals'
            scatter and the reading's error; None with fewer than :data:`MIN_INTERVALS` chunks, a singular
            system, or velocity changes lost in the noise.
        """
        if self.n < MIN_INTERVALS:
            return None
        AtA, Aty = self.AtA, self.Aty
        corrected = AtA.copy()
        corrected[0, 0] -= 2.0 * self.n * velocity_std * velocity_std
        scale = np.sqrt(np.maximum(np.diag(AtA), 1e-300))
        try:
            np.linalg.cholesky(corrected / np.outer(scale, scale))
            inv = np.linalg.inv(corrected / np.outer(scale, scale)) / np.outer(scale, scale)
        except np.linalg.LinAlgError:
            return None
        theta = inv @ Aty
        rss = max(self.yty - 2.0 * float(theta @ Aty) + float(theta @ AtA @ theta), 0.0)
        s2 = rss / (self.n - 3)
        # the chunks' noise: unit variance each, -1/2 between a full chunk and its successor
        noise = AtA - 0.5 * _symmetric(self.sums[16:22])
        return theta, inv @ (s2 * noise + _symmetric(self.sums[10:16])) @ inv, s2


def _symmetric(upper: list[float]) -> np.ndarray:
    """The symmetric 3 x 3 matrix of an upper triangle 00 01 02 11 12 22."""
    a, b, c, d, e, f = upper
    return np.array([[a, b, c], [b, d, e], [c, e, f]])


def consistent_readings(fits: dict[str, tuple[int, float]]) -> list[str]:
    """The readings whose residual variance is not significantly above the best one's, the best first.

    ``fits`` maps a reading to (degrees of freedom, residual variance).  A reading is kept when its variance
    is within the 95 % F quantile of the best one's: with noisy velocities the readings' variances differ by
    less than their own scatter (a wrong reading's error is mostly absorbed by the parameters -- the
    difference of 'held' and 'interval' over a chunk is kp-proportional to its dx), and the smallest would be
    picked by chance, 0.4 % off in m where its interval said 0.06 %.

    Parameters
    ----------
    fits : dict
        Reading name -> (dof > 0, residual variance >= 0).

    Returns
    -------
    list of str
        The consistent readings, smallest variance first.

    Examples
    --------
    >>> consistent_readings({"held": (50, 1.02e-12), "interval": (50, 1.0e-12), "equal": (200, 9.0e-12)})
    ['interval', 'held']
    """
    order = sorted(fits, key=lambda k: fits[k][1])
    best_dof, best = fits[order[0]]
    return [k for k in order if fits[k][1] <= best * _f_quantile(fits[k][0], best_dof)]


@functools.lru_cache(maxsize=4096)
def _f_quantile(dof: int, dof_best: int) -> float:
    return float(stats.f.ppf(0.95, dof, dof_best))
