"""A bag's verdict: the envelope of one joint's recorded trajectory, its theory and whether they agree.

:func:`analyze_bag` reads a rosbag2 MCAP bag (directory or bare ``.mcap``;
ours, ``ros2 bag record -s mcap``, ``rosbags``...), extracts one joint with the
CDR parser of :mod:`sdfric_ros.bags.cdr` and runs the monitor's estimator
(:func:`sdfric_ros.core.envelope.estimate_envelope`) on the header stamps.
With the loop parameters -- recorded in the bag's own /diagnostics
(:data:`sdfric_ros.core.diagnostics.LOOP_PARAMETERS`, as the monitor publishes
them) or given as a config, :mod:`sdfric_ros.bags.analysis_parameters` -- it adds the theory
(:func:`sdfric_ros.core.point_analysis.analytic` and
:func:`~sdfric_ros.core.point_analysis.predicted_envelope`) and the agreement.
A bag cut short is analysed up to its last complete chunk and marked truncated.

The text report and the plot are the CLI's (:mod:`sdfric_ros.cli.analyze`).

Examples
--------
>>> import tempfile
>>> from sdfric_ros.core.config import load_config
>>> from sdfric_ros.core.simulator import simulate
>>> from sdfric_ros.bags.trajectory_bag import write_trajectory_bag
>>> paper = load_config(); a = paper.point("A")
>>> run = simulate(paper.disk, paper.control(a), paper.initial, 5.0)
>>> with tempfile.TemporaryDirectory() as d:
...     bag = write_trajectory_bag(d, run.t, run.x, run.v, run.u)
...     result = analyze_bag(bag, config=paper.source, point="A")
>>> str(result.estimate.envelope), result.agrees, round(result.as_dict()["fc"], 4)
('concave', True, 0.0105)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypedDict

import numpy as np

from sdfric_ros.bags.analysis_parameters import config_parameters, diagnostics_parameters
from sdfric_ros.bags.cdr import JointSeries, joint_names
from sdfric_ros.bags.joint_reader import joint_series
from sdfric_ros.bags.interfaces import DIAGNOSTIC_ARRAY, JOINT_STATE
from sdfric_ros.bags.reader import BagContents, read_bag
from sdfric_ros.bags.writer import MESSAGES_LOST
from sdfric_ros.core.contracts import DECIDED_ENVELOPES, TABLE1_VELOCITY_AMPLITUDE
from sdfric_ros.core.diagnostics import LOOP_PARAMETERS
from sdfric_ros.core.envelope import EnvelopeEstimate, EnvelopeEstimator
from sdfric_ros.core.errors import BagError, UsageError
from sdfric_ros.core.identification import Identification, Identifier, with_envelope
from sdfric_ros.core.parameters import DiskParameters, control_from_mapping, disk_from_mapping
from sdfric_ros.core.point_analysis import analytic, finite_or_none, margins, predicted_envelope
from sdfric_ros.core.run_report import identification_keys, run_keys

__all__ = ["DEFAULT_JOINT", "THEORY_INPUTS", "SamplingStatistics", "AnalyzeResult", "BagAnalysis",
           "sampling_statistics", "diagnostics_parameters", "config_parameters", "pick_topic", "theory_of",
           "analyze_bag"]

DEFAULT_JOINT = "disk_joint"
#: The loop parameters without which there is no theory.
THEORY_INPUTS = ("kp", "sample_period", "inertia", "viscous_damping", "coulomb_friction")


class SamplingStatistics(TypedDict):
    """Sampling periods of the header stamps [s]."""

    n_samples: int
    dt_mean: float | None
    dt_min: float | None
    dt_max: float | None
    dt_jitter: float | None
    non_increasing: int


class AnalyzeResult(TypedDict):
    """``sdfric analyze --json``."""

    path: str
    topic: str
    joint: str
    n_messages: int
    truncated: bool
    truncation: str | None
    envelope: str
    r: float | None
    c: float | None
    q: float | None
    limit_cycle_amplitude: float | None
    delta: float | None
    kp: float | None
    fc: float | None
    t_rest: float | None
    x_rest: float | None
    n_amplitudes: int
    setpoint: float
    sampling: SamplingStatistics
    parameters_source: str | None
    parameters: dict
    theory: dict | None
    agrees: bool | None
    files: int
    messages_lost: int
    r_ci: list[float] | None
    c_ci: list[float] | None
    q_ci: list[float] | None
    fc_identified: float | None
    fc_ci: list[float] | None
    t_rest_stamp: int | None
    noise_std: float | None
    quantum: float | None
    hysteresis: float | None
    setpoint_estimated: float | None
    warnings: list[str]
    runs: list[dict]
    identified: dict | None
    margins: dict | None


def sampling_statistics(t: np.ndarray) -> SamplingStatistics:
    """Sampling-period statistics of the stamps [s]: mean, min, max, jitter (standard deviation).

    Parameters
    ----------
    t : numpy.ndarray
        The header stamps [s], in message order.

    Returns
    -------
    SamplingStatistics
        ``n_samples``; the periods' ``dt_mean``, ``dt_min``, ``dt_max`` and ``dt_jitter`` [s] (None for
        fewer than two stamps); ``non_increasing``: how many periods are <= 0.

    Examples
    --------
    >>> sampling_statistics(np.array([0.0, 1e-3, 3e-3]))["dt_max"]
    0.002
    """
    out: SamplingStatistics = {"n_samples": int(t.size), "dt_mean": None, "dt_min": None, "dt_max": None,
                               "dt_jitter": None, "non_increasing": 0}
    if t.size >= 2:
        dt = np.diff(t)
        out.update(dt_mean=float(np.mean(dt)), dt_min=float(np.min(dt)), dt_max=float(np.max(dt)),
                   dt_jitter=float(np.std(dt)), non_increasing=int(np.sum(dt <= 0.0)))
    return out


def pick_topic(bag: BagContents, topic: str | None) -> str:
    """The JointState topic to analyse: ``topic``, the bag's only one, or ``/joint_states``.

    Parameters
    ----------
    bag : BagContents
    topic : str, optional
        The topic asked for; None: chosen from the bag's JointState topics.

    Returns
    -------
    str
        The topic's name.

    Raises
    ------
    BagError
        ``topic`` is not in the bag or not a JointState, the bag has no JointState topic, or several
        and none of them ``/joint_states``.
    """
    js = [t for t, i in bag.topics.items() if i.msgtype == JOINT_STATE]
    if topic is not None:
        if topic not in bag.topics:
            raise BagError(f"--topic {topic!r} is not in the bag: topics {', '.join(bag.topics) or 'none'}")
        if bag.topics[topic].msgtype != JOINT_STATE:
            raise BagError(f"--topic {topic!r} has type {bag.topics[topic].msgtype}: a {JOINT_STATE} is needed")
        return topic
    if not js:
        raise BagError(f"bag {str(bag.path)!r} has no {JOINT_STATE} topic: topics "
                       f"{', '.join(f'{t} ({i.msgtype})' for t, i in bag.topics.items()) or 'none'}")
    if len(js) > 1:
        if "/joint_states" in js:
            return "/joint_states"
        raise BagError(f"bag has several JointState topics ({', '.join(js)}): choose one with --topic")
    return js[0]


def _pick_joint(messages: list[tuple[int, bytes]], topic: str, joint: str | None, recorded: object) -> str:
    if joint is not None:
        return joint
    seen = joint_names(messages)
    if isinstance(recorded, str) and recorded in seen:
        return recorded
    if len(seen) == 1:
        return seen[0]
    if DEFAULT_JOINT in seen:
        return DEFAULT_JOINT
    raise BagError(f"topic {topic!r} has joints {', '.join(seen) or 'none'}: choose one with --joint")


def theory_of(params: dict, estimate: EnvelopeEstimate, x_first: float, setpoint: float,
              measured_dt: float | None) -> tuple[dict | None, bool | None]:
    """The theory for recorded parameters and whether the measured envelope agrees (None: undecided).

    The predicted envelope is classified from the measured first amplitude (or ``|x0 - x_d|``).

    Parameters
    ----------
    params : dict
        The loop parameters (:func:`diagnostics_parameters`, :func:`config_parameters`); the theory
        needs every one of :data:`THEORY_INPUTS` as a float.
    estimate : EnvelopeEstimate
        The measured run.
    x_first : float
        The first recorded position [rad]: ``x0`` where ``params`` has no ``initial_position``.
    setpoint : float
        x_d [rad].
    measured_dt : float, optional
        The mean measured sample period [s], stored as ``sample_period_measured``.

    Returns
    -------
    theory : dict or None
        The analytic keys (:func:`~sdfric_ros.core.point_analysis.analytic`) with the predicted
        ``envelope``, ``r``, ``c``, ``q`` (all None where the predicted c is not finite) and ``delta``;
        None without the inputs.
    agrees : bool or None
        Whether the predicted envelope is the measured one; None without a theory, without a finite
        prediction or when the measured envelope is undecided.
    """
    if not all(isinstance(params.get(k), float) for k in THEORY_INPUTS):
        return None, None
    disk = disk_from_mapping(params)
    control = control_from_mapping(params, setpoint)
    x0 = float(params["initial_position"]) - setpoint if isinstance(params.get("initial_position"), float) \
        else x_first - setpoint
    theory: dict = dict(analytic("bag", disk, control, x0, params.get("velocity_amplitude",
                                                                      TABLE1_VELOCITY_AMPLITUDE)))
    first = estimate.amplitudes[0] if estimate.amplitudes else x0
    predicted = predicted_envelope(disk, control, first)
    agrees = None
    if math.isfinite(predicted.c):
        theory.update({"envelope": predicted.envelope, "r": finite_or_none(predicted.r),
                       "c": finite_or_none(predicted.c), "q": finite_or_none(predicted.q)})
        if estimate.envelope in DECIDED_ENVELOPES:
            agrees = predicted.envelope == estimate.envelope
    else:
        theory.update({"envelope": None, "r": None, "c": None, "q": None})
    theory["delta"] = finite_or_none(predicted.delta)
    if measured_dt is not None:
        theory["sample_period_measured"] = measured_dt
    return theory, agrees


@dataclass
class BagAnalysis:
    """Everything ``sdfric analyze`` reports (:meth:`as_dict` is its ``--json``).

    ``estimate`` is the first run's (the top level of the JSON); ``runs`` holds every run's estimate,
    ``theories`` and ``agreements`` theirs.
    """

    path: str
    topic: str
    joint: str
    n_messages: int
    truncated: bool
    truncation: str
    estimate: EnvelopeEstimate
    sampling: SamplingStatistics
    setpoint: float
    parameters: dict = field(default_factory=dict)
    parameters_source: str | None = None
    theory: dict | None = None
    agrees: bool | None = None
    series: JointSeries | None = None
    files: int = 1  #: MCAP files of the bag (a split recording has several)
    messages_lost: int = 0  #: messages the recorder dropped because its cache was full (metadata.yaml)
    runs: list[EnvelopeEstimate] = field(default_factory=list)
    theories: list[dict | None] = field(default_factory=list)
    agreements: list[bool | None] = field(default_factory=list)
    identification: Identification | None = None  #: with --identify
    margins: dict | None = None
    margins_disk: str | None = None  #: "identified" or "configured"
    t0_ns: int | None = None  #: the first stamp: the runs' times count from it

    @property
    def kp(self) -> float | None:
        kp = self.parameters.get("kp")
        return float(kp) if isinstance(kp, float) else None

    def run_dict(self, k: int) -> dict:
        """One run's keys (:func:`sdfric_ros.core.run_report.run_keys`), its theory and agreement.

        Parameters
        ----------
        k : int
            The run's index in :attr:`runs`.

        Returns
        -------
        dict
            The run's keys, ``theory_envelope`` (None without a predicted envelope) and ``agrees``.
        """
        out = run_keys(self.runs[k], self.kp, self.t0_ns)
        out["theory_envelope"] = (self.theories[k] or {}).get("envelope")
        out["agrees"] = self.agreements[k]
        return out

    def as_dict(self) -> AnalyzeResult:
        """The analysis as JSON-ready values (``sdfric analyze --json``).

        Returns
        -------
        AnalyzeResult
            The first run's estimate at the top level (inf and NaN as None), ``runs`` for every run.
        """
        e = self.estimate
        kp = self.kp
        first = run_keys(e, kp, self.t0_ns)
        return {"path": self.path, "topic": self.topic, "joint": self.joint, "n_messages": self.n_messages,
                "truncated": self.truncated, "truncation": self.truncation or None,
                "envelope": e.envelope, "r": finite_or_none(e.r), "c": finite_or_none(e.c),
                "q": finite_or_none(e.q), "limit_cycle_amplitude": finite_or_none(e.limit_cycle_amplitude),
                "delta": finite_or_none(e.delta), "kp": kp,
                "fc": finite_or_none(e.friction(kp)) if kp is not None else None,
                "t_rest": finite_or_none(e.t_rest), "x_rest": finite_or_none(e.x_rest),
                "n_amplitudes": len(e.amplitudes), "setpoint": self.setpoint, "sampling": self.sampling,
                "parameters_source": self.parameters_source, "parameters": self.parameters,
                "theory": self.theory, "agrees": self.agrees, "files": self.files,
                "messages_lost": self.messages_lost,
                **{k: first[k] for k in ("r_ci", "c_ci", "q_ci", "fc_identified", "fc_ci", "t_rest_stamp",
                                         "noise_std", "quantum", "hysteresis", "setpoint_estimated", "warnings")},
                "runs": [self.run_dict(k) for k in range(len(self.runs))],
                "identified": None if self.identification is None else identification_keys(self.identification),
                "margins": None if self.margins is None else {**self.margins, "disk": self.margins_disk}}


def _number(params: dict, name: str) -> float | None:
    value = params.get(name)
    return float(value) if isinstance(value, float) else None


def analyze_bag(path: str | Path, *, topic: str | None = None, joint: str | None = None,
                config: str | None = None, point: str | None = None, identify: bool = False,
                hysteresis: float | None = None, noise: float | None = None) -> BagAnalysis:
    """Read a bag, split it into runs and estimate each run's envelope for one joint.

    Parameters
    ----------
    path : path-like
        A bag directory or a ``.mcap`` file.
    topic, joint : str, optional
        The JointState topic and joint (defaults: see :func:`pick_topic`; the recorded
        ``joint_name``, the only joint, or ``disk_joint``).
    config, point : str, optional
        Loop parameters from a config file (they override the recorded ones).
    identify : bool
        Also identify m, b, fC from the recorded torque (``effort``) and velocity.
    hysteresis, noise : float, optional
        The estimator's reversal hysteresis and position noise [rad] instead of the recorded or
        configured ones (``hysteresis`` 0 or ``noise`` < 0: estimated from the data).

    Returns
    -------
    BagAnalysis

    Raises
    ------
    InputError
        An unusable bag, topic, joint or config (:class:`BagError`, :class:`ConfigError`...).
    """
    if point is not None and config is None:
        raise UsageError(f"--point {point!r} needs --config FILE (the points are a config's)")
    bag = read_bag(path, types=(JOINT_STATE, DIAGNOSTIC_ARRAY))
    name = pick_topic(bag, topic)
    messages = bag.messages.get(name, [])
    if not messages:
        why = f" (truncated: {bag.truncation})" if bag.truncated else ""
        raise BagError(f"topic {name!r} of bag {str(bag.path)!r} holds no complete message{why}")
    params = diagnostics_parameters(bag)
    source = "diagnostics" if any(k in params for k in LOOP_PARAMETERS) else None
    if config is not None:
        params.update(config_parameters(config, point))
        source = f"config {config}"
    joint = _pick_joint(messages, name, joint, params.get("joint_name"))
    series = joint_series(messages, joint)
    if series.t.size == 0:
        raise BagError(f"--joint {joint!r} is not in topic {name!r}: joints "
                       f"{', '.join(joint_names(messages)) or 'none'}")
    setpoint = float(params["setpoint"]) if isinstance(params.get("setpoint"), float) else 0.0
    # the monitor's estimator settings when it recorded them (or the config's), so that both give the same verdict
    if hysteresis is None:
        hysteresis = _number(params, "hysteresis_setting")
    if noise is None:
        noise = _number(params, "noise_setting")
    rest_time = _number(params, "rest_time") or 0.05
    est = EnvelopeEstimator(setpoint=setpoint, hysteresis=hysteresis if hysteresis and hysteresis > 0 else None,
                            rest_time=rest_time if rest_time > 0 else 0.05,
                            noise=noise if noise is not None and noise >= 0.0 else None)
    times = series.relative_times()
    ident = Identifier() if identify else None
    _feed(est, ident, times, series)
    runs = est.runs()
    sampling = sampling_statistics(series.t)
    theories, agreements = [], []
    x_first = float(series.x[0])
    for run in runs:
        theory, agrees = theory_of(params, run, x_first, setpoint, sampling["dt_mean"])
        theories.append(theory)
        agreements.append(agrees)
    estimate = runs[0]
    identification = None
    kp, tau = _number(params, "kp"), _number(params, "sample_period")
    if ident is not None:
        identification = with_envelope(ident.result(), estimate.r, estimate.r_ci, estimate.delta, estimate.delta_ci,
                                       kp, tau)
    margin, margin_disk = _margins(params, estimate, identification, setpoint, x_first)
    t0 = int(series.stamps[0]) if series.stamps is not None and series.stamps.size else None
    return BagAnalysis(str(bag.path), name, joint, len(messages), bag.truncated, bag.truncation, estimate,
                       sampling, setpoint, dict(params), source, theories[0], agreements[0], series, len(bag.files),
                       messages_lost(bag), runs, theories, agreements, identification, margin, margin_disk, t0)


def _feed(est: EnvelopeEstimator, ident: Identifier | None, times: np.ndarray, series: JointSeries) -> None:
    """The samples in order into the estimator (and the identifier, which never spans two runs)."""
    if ident is None:
        est.update_many(times.tolist(), series.x.tolist())
        return
    runs = est.n_runs
    update = est.update
    for t, x, v, u in zip(times.tolist(), series.x.tolist(), series.v.tolist(), series.effort.tolist()):
        update(t, x)
        if est.n_runs != runs:
            runs = est.n_runs
            ident.break_run()
        ident.update(t, x, v, u)


def _margins(params: dict, estimate: EnvelopeEstimate, ident: Identification | None, setpoint: float,
             x_first: float) -> tuple[dict | None, str | None]:
    """The margins of the identified disk (when identified) or the configured one, at the recorded (tau, kp)."""
    kp, tau = _number(params, "kp"), _number(params, "sample_period")
    if kp is None or tau is None or kp <= 0.0:
        return None, None
    disk, which = None, None
    if ident is not None and ident.identified and ident.inertia > 0.0 and (ident.viscous_damping or 0.0) >= 0.0 \
            and (ident.coulomb_friction or 0.0) >= 0.0:
        disk, which = DiskParameters(ident.inertia, ident.viscous_damping, ident.coulomb_friction), "identified"
    elif all(isinstance(params.get(k), float) for k in ("inertia", "viscous_damping", "coulomb_friction")):
        disk = disk_from_mapping(params)
        which = "configured"
    if disk is None:
        return None, None
    first = estimate.amplitudes[0] if estimate.amplitudes else x_first - setpoint
    v_amp = _number(params, "velocity_amplitude") or TABLE1_VELOCITY_AMPLITUDE
    control = control_from_mapping({**params, "sample_period": tau, "kp": kp}, setpoint)
    return dict(margins(disk, control, first, v_amp)), which


def messages_lost(bag: BagContents) -> int:
    """The messages the recorder dropped because its cache was full (``custom_data`` of metadata.yaml).

    Parameters
    ----------
    bag : BagContents

    Returns
    -------
    int
        The sum over topics of :data:`~sdfric_ros.bags.writer.MESSAGES_LOST`; 0 if absent or unreadable.
    """
    import json
    text = ((bag.metadata or {}).get("custom_data") or {}).get(MESSAGES_LOST)
    try:
        return int(sum(json.loads(text).values())) if text else 0
    except (ValueError, TypeError, AttributeError):
        return 0
