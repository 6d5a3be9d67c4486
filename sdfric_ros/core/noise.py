"""The measurement noise and the encoder step of a position signal, estimated online from the data.

:class:`NoiseEstimator` gives sigma-hat, the standard deviation of white position
noise: the third differences ``x[j] - 3 x[j-1] + 3 x[j-2] - x[j-3]`` are cut into windows of
:data:`WINDOW`; each window's robust scale (1.4826 MAD / sqrt 20: the third
difference of white noise has variance 20 sigma^2) goes into a histogram, and
sigma-hat is its :data:`QUANTILE`.  Windows where the disk stands still measure the
noise alone; windows in motion also see the signal's own curvature, so they can
only make sigma-hat larger -- an overestimate, which is the safe side for a
hysteresis.

:class:`LatticeEstimator` gives q-hat, the encoder step, when the positions lie on a
lattice: the smallest step between consecutive samples, once at least
:data:`LATTICE_FRACTION` of the last :data:`LATTICE_HISTORY` non-zero steps (and at
least :data:`LATTICE_MIN_STEPS` of them) are integer multiples of it (within float
rounding); else 0.  A new, smaller step is checked against the remembered steps at
once, so a fast encoder whose one-count steps first appear near a rest has its
q-hat there, not :data:`LATTICE_MIN_STEPS` slow steps later.

Both are fed one sample at a time and depend only on the order of the samples, so
the monitor (sample by sample) and ``sdfric analyze`` (a whole bag) get the same
values from the same data.

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(1)
>>> noise = NoiseEstimator()
>>> for x in 0.3 + 2e-4 * rng.standard_normal(4000):
...     _ = noise.update(float(x))
>>> round(noise.sigma() / 2e-4, 1)   # a low quantile of noisy window scales: a little under sigma
0.8
>>> lattice = LatticeEstimator()
>>> for k in rng.integers(-3, 4, 500).cumsum():
...     lattice.update(float(k) * 2 * np.pi / 4096)
>>> lattice.quantum() * 4096 / (2 * np.pi)
1.0
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

__all__ = ["WINDOW", "QUANTILE", "NoiseEstimator", "LatticeEstimator"]

#: Third differences per window.
WINDOW = 32
#: sigma-hat is this quantile of the window scales (quiet windows are at the bottom).
QUANTILE = 0.2
#: Steps on the lattice needed before q-hat is believed.
LATTICE_MIN_STEPS = 50
#: Fraction of the steps that must be integer multiples of q-hat.
LATTICE_FRACTION = 0.99
#: Non-zero steps remembered: a new candidate q-hat is checked against them.
LATTICE_HISTORY = 512
_MAX_COUNTS = 1e6  # a step of more counts than this is not an encoder's
_BINS_PER_DECADE = 100
_LOG_LOW, _LOG_HIGH = -16, 4  # window scales outside are clipped to the end bins
_N_BINS = (_LOG_HIGH - _LOG_LOW) * _BINS_PER_DECADE
_SCALE = 1.4826 / math.sqrt(20.0)
_HALF = WINDOW // 2


class NoiseEstimator:
    """sigma-hat of white position noise from windows of third differences (see the module docstring)."""

    def __init__(self) -> None:
        self.counts = np.zeros(_N_BINS, dtype=np.int64)
        self.zero_windows = 0  # windows whose scale is exactly 0 (a noise-free standstill)
        self.n_windows = 0
        self._x1: float | None = None
        self._x2: float | None = None
        self._x3: float | None = None
        self._window: list[float] = []
        self._sigma: float | None = None  # sigma() of the windows so far (it changes only when one is added)

    def update(self, x: float) -> bool:
        """Feed one position; True when a window was completed (sigma-hat may have changed).

        Parameters
        ----------
        x : float
            The next position sample [rad].

        Returns
        -------
        bool
        """
        x1, x2, x3 = self._x1, self._x2, self._x3
        self._x3, self._x2, self._x1 = x2, x1, x
        if x3 is None:
            return False
        window = self._window
        window.append(x - 3.0 * (x1 - x2) - x3)
        if len(window) < WINDOW:
            return False
        window.sort()
        median = 0.5 * (window[_HALF - 1] + window[_HALF])
        deviations = sorted(abs(d - median) for d in window)
        self._add(_SCALE * 0.5 * (deviations[_HALF - 1] + deviations[_HALF]))
        window.clear()
        return True

    def _add(self, scale: float) -> None:
        self.n_windows += 1
        self._sigma = None
        if scale <= 0.0:
            self.zero_windows += 1
            return
        k = int((math.log10(scale) - _LOG_LOW) * _BINS_PER_DECADE)
        self.counts[min(max(k, 0), _N_BINS - 1)] += 1

    def sigma(self) -> float | None:
        """sigma-hat [rad] (None before the first window; 0 when the quantile window is noise-free).

        Returns
        -------
        float or None
            The centre of the histogram bin holding the :data:`QUANTILE` of the window scales (100 bins
            a decade: within 1.2 % of the scale itself).
        """
        if self._sigma is None and self.n_windows:  # asked for every sample (the identifier): computed once a window
            rank = QUANTILE * (self.n_windows - 1)
            if rank < self.zero_windows:
                self._sigma = 0.0
            else:
                k = int(np.searchsorted(np.cumsum(self.counts), rank - self.zero_windows, side="right"))
                self._sigma = 10.0 ** (_LOG_LOW + (min(k, _N_BINS - 1) + 0.5) / _BINS_PER_DECADE)
        return self._sigma


class LatticeEstimator:
    """q-hat, the encoder step, if every step between samples is a multiple of the smallest one."""

    def __init__(self) -> None:
        self._prev: float | None = None
        self.step = math.inf  # the smallest non-zero step seen (the candidate q)
        self._steps: deque[float] = deque(maxlen=LATTICE_HISTORY)  # the last non-zero steps
        self._on: deque[bool] = deque(maxlen=LATTICE_HISTORY)  # whether each is a multiple of the candidate
        self.n_on = 0  # of the remembered steps, integer multiples of the candidate

    @property
    def n_steps(self) -> int:
        """Non-zero steps checked against the candidate (the remembered ones)."""
        return len(self._steps)

    @staticmethod
    def _fits(d: float, q: float) -> bool:
        counts = d / q
        return counts <= _MAX_COUNTS and abs(counts - round(counts)) <= 1e-6 * max(1.0, counts)

    def update(self, x: float) -> None:
        """Feed one position; a non-zero step from the previous one is checked against the candidate q.

        Parameters
        ----------
        x : float
            The next position sample [rad].
        """
        prev, self._prev = self._prev, x
        if prev is None:
            return
        d = abs(x - prev)
        if d == 0.0:
            return
        q = self.step
        if d < q * (1.0 - 1e-6):  # a smaller step: the new candidate, checked against the remembered steps
            self.step = q = d
            self._on = deque((self._fits(s, q) for s in self._steps), maxlen=LATTICE_HISTORY)
            self.n_on = sum(self._on)
        counts = d / q  # self._fits(d, q), inline: this runs for every moving sample
        on = counts <= _MAX_COUNTS and abs(counts - round(counts)) <= 1e-6 * max(1.0, counts)
        steps, flags = self._steps, self._on
        if len(flags) == LATTICE_HISTORY:
            self.n_on -= flags[0]
        steps.append(d)
        flags.append(on)
        self.n_on += on

    def quantum(self) -> float:
        """q-hat [rad], or 0 when the positions are not on a lattice (or too few steps were seen).

        Returns
        -------
        float
            The smallest non-zero step seen, once at least :data:`LATTICE_MIN_STEPS` steps are remembered and
            :data:`LATTICE_FRACTION` of them are integer multiples of it; else 0.0.
        """
        if self.n_steps < LATTICE_MIN_STEPS or self.n_on < LATTICE_FRACTION * self.n_steps:
            return 0.0
        return self.step
