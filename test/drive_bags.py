"""Bags a real drive would record, written with rosbags (not this package's writer): an exact simulation at a
paper point sampled at 1 kHz, distorted the way a drive's /joint_states are (noise, encoder counts, flicker,
timing faults), with the loop parameters in /diagnostics as another node would publish them."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from sdfric_ros.bench.estimator import exact_amplitudes as bench_exact_amplitudes
from sdfric_ros.core.config import load_config
from sdfric_ros.core.simulator import SimulationResult, simulate

TS = get_typestore(Stores.ROS2_JAZZY)
PAPER = load_config()
EXPECTED = {"A": "concave", "C": "concave", "D": "linear", "E": "concave", "B": "growing", "F": "convex"}


@dataclass
class Drive:
    """A trajectory as a drive reports it."""

    t: np.ndarray  # header stamps [s] (relative)
    x: np.ndarray
    v: np.ndarray | None
    u: np.ndarray | None  # the applied torque, held from each sample (a drive's effort state)
    run: SimulationResult
    point: str

    @property
    def kp(self) -> float:
        return PAPER.point(self.point).kp


def exact_amplitudes(run: SimulationResult, x0: float = 0.4) -> np.ndarray:
    """The signed half-cycle amplitudes of the exact simulation (its reversal and stick events), A_0 > 0."""
    return bench_exact_amplitudes(run, x0)


def drive(point: str, *, duration: float = 3.0, rate: float = 1000.0, sigma: float = 0.0,
          counts: int | None = None, flicker: float = 0.0, v_noise: float = 0.0, seed: int = 0,
          offset: float | None = None) -> Drive:
    """Sample the exact run at ``rate``; Gaussian position noise ``sigma``; an encoder of ``counts`` per
    revolution (rounding, with ``flicker`` counts of noise before it, at a random zero unless ``offset``)."""
    p = PAPER.point(point)
    control = PAPER.control(p)
    run = simulate(PAPER.disk, control, PAPER.initial, duration)
    t = np.arange(0.0, duration, 1.0 / rate)
    x, v = run.dense(t)
    rng = np.random.default_rng(seed)
    y = x + sigma * rng.standard_normal(t.size) if sigma else x.copy()
    if counts:
        q = 2 * math.pi / counts
        zero = rng.uniform(0.0, q) if offset is None else offset
        y = q * np.round((y + zero + flicker * q * rng.standard_normal(t.size)) / q) - zero
    vv = v + v_noise * rng.standard_normal(t.size) if v_noise else v
    u = run.u[np.minimum((t / p.sample_period + 1e-9).astype(np.int64), run.n_samples - 1)]
    return Drive(t, y, vv, u, run, point)


def loop_parameters(point: str, **extra: float) -> dict[str, str]:
    p = PAPER.point(point)
    d = PAPER.disk
    values = {"kp": p.kp, "sample_period": p.sample_period, "inertia": d.inertia,
              "viscous_damping": d.viscous_damping, "coulomb_friction": d.coulomb_friction, "setpoint": 0.0,
              "initial_position": PAPER.initial.position, **extra}
    return {k: repr(float(v)) for k, v in values.items()}


def write_bag(path: Path, d: Drive, *, stamps_ns: np.ndarray | None = None, velocity: bool = True,
              effort: bool = True, joints: tuple[str, ...] = ("disk_joint",), parameters: dict | None = None,
              order: np.ndarray | None = None) -> Path:
    """A rosbag2 MCAP bag of ``d`` written by rosbags: /joint_states (+ a /diagnostics status of parameters)."""
    JointState = TS.types["sensor_msgs/msg/JointState"]
    Header, Time = TS.types["std_msgs/msg/Header"], TS.types["builtin_interfaces/msg/Time"]
    DiagnosticArray = TS.types["diagnostic_msgs/msg/DiagnosticArray"]
    DiagnosticStatus = TS.types["diagnostic_msgs/msg/DiagnosticStatus"]
    KeyValue = TS.types["diagnostic_msgs/msg/KeyValue"]
    base = 1_700_000_000 * 10**9  # epoch stamps, as a drive's clock gives them
    ns = base + (np.round(d.t * 1e9).astype(np.int64) if stamps_ns is None else stamps_ns)
    index = np.arange(ns.size) if order is None else order
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        js = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=TS)
        diag = writer.add_connection("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", typestore=TS)
        if parameters:
            status = DiagnosticStatus(level=0, name="my_driver", message="ok", hardware_id="",
                                      values=[KeyValue(key=k, value=v) for k, v in parameters.items()])
            msg = DiagnosticArray(header=Header(stamp=Time(sec=int(base // 10**9), nanosec=0), frame_id=""),
                                  status=[status])
            writer.write(diag, int(ns[0]), TS.serialize_cdr(msg, "diagnostic_msgs/msg/DiagnosticArray"))
        n = len(joints)
        k = joints.index("disk_joint")
        log = 0
        for j in index.tolist():
            stamp = int(ns[j])
            pos = np.zeros(n)
            pos[k] = d.x[j]
            vel = np.zeros(n)
            eff = np.zeros(n)
            if velocity and d.v is not None:
                vel[k] = d.v[j]
            if effort and d.u is not None:
                eff[k] = d.u[j]
            msg = JointState(header=Header(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id=""),
                             name=list(joints), position=pos,
                             velocity=vel if velocity else np.zeros(0), effort=eff if effort else np.zeros(0))
            log = max(log + 1, stamp + 20_000)  # the arrival order is the write order
            writer.write(js, log, TS.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
    return path
