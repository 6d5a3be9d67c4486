"""Typed contracts shared by the simulators, the estimator, the CLI and the nodes (docs/design.md).

* :class:`Outcome` -- what an exact simulation ends in; the scalar simulator
  returns the member, the batch simulator stores its :attr:`Outcome.code`.
* :class:`Envelope` -- the envelope classes of the half-cycle map (section 4 of
  the design).
* :class:`Region` -- where the frictionless multipliers lie.
* ``TypedDict`` s of the JSON objects the CLI prints (``points``,
  ``stability``, ``simulate``).

Both enums are ``StrEnum`` s: they compare equal to, format as and JSON-encode
as their values, so ``outcome == "rest"`` and ``json.dumps`` keep working.

Examples
--------
>>> Outcome.REST == "rest", Outcome.from_code(Outcome.GROWING.code)
(True, <Outcome.GROWING: 'growing'>)
>>> import json; json.dumps({"envelope": Envelope.CONCAVE})
'{"envelope": "concave"}'
"""

from __future__ import annotations

from enum import StrEnum
from typing import Literal, TypedDict

__all__ = ["Outcome", "Envelope", "Region", "DECIDED_ENVELOPES", "AnalyticRow", "SimulationRow", "PointRow",
           "SimulateRow", "TABLE1_VELOCITY_AMPLITUDE"]

#: Table 1 (right) of the paper: the describing function's velocity amplitude V [rad/s].
TABLE1_VELOCITY_AMPLITUDE = 32.4593


class Outcome(StrEnum):
    """How an exact simulation ends (the ``outcome`` key)."""

    REST = "rest"  #: stuck with |u| <= fC at a sampling instant: nothing changes any more
    GROWING = "growing"  #: a half-cycle amplitude exceeded the first one by the growth factor
    UNDECIDED = "undecided"  #: still moving at the end, neither growing nor a limit cycle
    LIMIT_CYCLE = "limit_cycle"  #: the last four half-cycle amplitudes agree within 0.1 %

    @property
    def code(self) -> int:
        """The small integer the batch simulator stores (int8 arrays)."""
        return _CODES[self]

    @classmethod
    def from_code(cls, code: int) -> "Outcome":
        """The member of a stored :attr:`code` (the inverse of :attr:`code`).

        Parameters
        ----------
        code : int
            0 to 3 (any integer type, e.g. a numpy int8).

        Returns
        -------
        Outcome

        Raises
        ------
        KeyError
            Not a code of a member.
        """
        return _BY_CODE[int(code)]


_CODES = {member: k for k, member in enumerate(Outcome)}
_BY_CODE = {k: member for member, k in _CODES.items()}


class Envelope(StrEnum):
    """Envelope classes of the fitted half-cycle map A_{k+1} = r A_k - c."""

    CONCAVE = "concave"
    LINEAR = "linear"
    CONVEX = "convex"
    GROWING = "growing"
    REST = "rest"
    TOO_FEW_CYCLES = "too_few_cycles"
    UNDECIDED = "undecided"  #: the fit's 95 % interval of q straddles a class limit


#: The classes that are a verdict on the envelope's shape (compared with the theory).
DECIDED_ENVELOPES = (Envelope.CONCAVE, Envelope.LINEAR, Envelope.CONVEX, Envelope.GROWING)

Region = Literal["complex", "real_positive", "real_negative"]


class AnalyticRow(TypedDict):
    """The analytic keys of ``sdfric stability --json`` (and the first keys of ``points``)."""

    name: str
    tau: float
    kp: float
    theta: float | None
    p: float | None
    sigma: float | None
    delta: float | None
    rho: float | None
    vartheta: float | None
    region: Region
    frictionless_stable: bool
    df_stable: bool | None
    coulomb_stable: bool
    x0_cr: float | None
    kp_cr: float | None
    kp_max: float | None
    kp_cr_method: str
    kp_passivity: float | None
    rest_band: float | None


class SimulationRow(TypedDict):
    """What the exact simulation of a point adds."""

    outcome: str
    t_rest: float | None
    x_rest: float | None
    envelope: str
    r: float | None
    c: float | None


class PointRow(AnalyticRow, SimulationRow):
    """One object of ``sdfric points --json``."""


class SimulateRow(SimulationRow):
    """``sdfric simulate --json``."""

    n_reversals: int
    n_samples: int
