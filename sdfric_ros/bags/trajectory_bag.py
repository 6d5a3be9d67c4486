"""A sampled trajectory written as a bag: what a recording of the plant looks like (tests, demos, benchmarks)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

from sdfric_ros.bags.cdr import encode_diagnostic_array, joint_state_encoder
from sdfric_ros.bags.interfaces import DIAGNOSTIC_ARRAY, JOINT_STATE
from sdfric_ros.bags.writer import BagWriter
from sdfric_ros.core.diagnostics import to_text

__all__ = ["write_trajectory_bag"]


def write_trajectory_bag(bag_dir: str | os.PathLike, t: Sequence[float], x: Sequence[float],
                         v: Sequence[float], u: Sequence[float] | None = None, *, joint: str = "disk_joint",
                         parameters: dict[str, object] | None = None, compression: str = "zstd",
                         name: str | None = None, t0_ns: int = 0, chunk_size: int = 1024 * 1024,
                         max_bag_size: int = 0, max_bag_duration: float = 0.0) -> Path:
    """Write a sampled trajectory as a bag: what a recording of the plant looks like (tests, demos, benchmarks).

    Parameters
    ----------
    bag_dir : path-like
        Parent folder of the new bag.
    t, x, v : sequence of float
        Header stamps [s], positions [rad], velocities [rad/s].
    u : sequence of float, optional
        The applied torques [N m] (JointState ``effort``; zeros if None).
    joint : str
        The joint's name.
    parameters : dict, optional
        Loop parameters written as one /diagnostics status first (``sdfric analyze`` reads them).
    compression, name, chunk_size, max_bag_size, max_bag_duration
        As :class:`BagWriter`.
    t0_ns : int
        Receive time of the first message [ns]; each message is received at ``t0_ns + t``.

    Returns
    -------
    Path
        The bag directory.

    Raises
    ------
    BagError
        ``bag_dir`` cannot be written.
    BagWriteError
        Writing failed on the way (disk full).
    """
    with BagWriter(bag_dir, compression=compression, name=name, chunk_size=chunk_size, max_bag_size=max_bag_size,
                   max_bag_duration=max_bag_duration) as w:
        w.add_topic("/joint_states", JOINT_STATE)
        if parameters:
            w.add_topic("/diagnostics", DIAGNOSTIC_ARRAY)
            values = {k: to_text(float(val) if isinstance(val, (int, float)) and not isinstance(val, bool) else val)
                      for k, val in parameters.items()}
            w.write("/diagnostics", encode_diagnostic_array(float(t[0]), [
                {"level": 0, "name": "monitor: envelope", "message": "parameters", "values": values}]), t0_ns)
        encode = joint_state_encoder((joint,))
        us = u if u is not None else [0.0] * len(t)
        for ti, xi, vi, ui in zip(t, x, v, us):
            ti = float(ti)
            w.write("/joint_states", encode(ti, (float(xi),), (float(vi),), (float(ui),)), t0_ns + int(round(ti * 1e9)))
    if w.error is not None:
        raise w.error
    return w.path
