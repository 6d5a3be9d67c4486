"""Independent reference: Eq. 1 integrated with scipy ``solve_ivp`` and velocity-zero events.

This is the "obvious alternative" to the closed-form simulator, used to verify
it (tests) and to time it (``sdfric bench sim``).  Each sampling interval is
integrated with the held torque; a direction-aware terminal event stops the
slip phase where the velocity crosses zero, then the same stick/restart rule as
in the paper's model is applied and integration resumes.

The extensions are written here independently of :mod:`sdfric_ros.core.simulator`: the
delayed torque is looked up as "the last command whose ``t_k + d`` has passed" (not a ring of
pending commands), the interval is cut at that switching instant, the stick test uses fS.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState
from sdfric_ros.core.simulator import check_samples


def ode_interval(x: float, v: float, u: float, dt: float, disk: DiskParameters, *, rtol: float = 1e-12,
                 atol: float = 1e-15, method: str = "DOP853") -> tuple[float, float]:
    """State after ``dt`` with the torque ``u`` held, by the ODE solver with velocity-zero events.

    Parameters
    ----------
    x, v, u, dt : float
        Start state [rad, rad/s], held torque [N m], interval [s].
    disk : DiskParameters
    rtol, atol : float
        Solver tolerances.
    method : str
        The ``solve_ivp`` method.

    Returns
    -------
    (float, float)
        x and v at the end of the interval; at a velocity zero the same stick/restart rule as the
        exact simulator is applied and integration resumes.
    """
    m, b, fc, fs = disk.inertia, disk.viscous_damping, disk.coulomb_friction, disk.static_friction
    t = 0.0
    while t < dt:
        if v == 0.0:
            if abs(u) <= fs:
                return x, 0.0  # stuck until the next sample
            s = 1.0 if u > 0 else -1.0
        else:
            s = 1.0 if v > 0 else -1.0

        def rhs(_t, y, s=s):
            return (y[1], (u - fc * s - b * y[1]) / m)

        def zero_velocity(_t, y):
            return y[1]

        zero_velocity.terminal = True
        zero_velocity.direction = -s
        sol = solve_ivp(rhs, (t, dt), (x, v), method=method, rtol=rtol, atol=atol, events=zero_velocity)
        if sol.status == 1 and sol.t_events[0].size:
            t = float(sol.t_events[0][0])
            x, v = float(sol.y_events[0][0][0]), 0.0
        else:
            return float(sol.y[0, -1]), float(sol.y[1, -1])
    return x, v


def simulate_ode(disk: DiskParameters, control: ControlParameters, initial: InitialState, duration: float,
                 **solver) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sampled ``(t, x, v)`` of Eq. 1 from the ODE solver, at the sampling instants of :func:`simulate`.

    Parameters
    ----------
    disk, control, initial : DiskParameters, ControlParameters, InitialState
        Every extension included: fS, kd, the input delay, the position quantum.
    duration : float
        Simulated time [s].
    **solver
        Passed to :func:`ode_interval` (``rtol``, ``atol``, ``method``).

    Returns
    -------
    (ndarray, ndarray, ndarray)
        t, x, v.  Like the exact simulator it stops integrating once the disk sticks at a sampling
        instant with every torque still to act within ``+-fS`` (and no derivative term).
    """
    tau = control.sample_period
    delay = control.input_delay
    n = check_samples(duration, tau)
    ts = np.arange(n) * tau
    xs, vs = np.empty(n), np.empty(n)
    commands: list[float] = []
    x, v = initial.position, initial.velocity
    seen_prev = None

    def torque_at(t: float) -> float:
        """The command acting at time t: the last one computed at k tau with k tau + d <= t (0 before)."""
        k = int(np.floor((t - delay) / tau + 1e-9))
        return commands[k] if 0 <= k < len(commands) else 0.0

    for j in range(n):
        seen = control.measure(x)
        u = control.command(seen, seen_prev)
        commands.append(u)
        xs[j], vs[j] = x, v
        t_j = j * tau
        acting = int(np.floor((t_j - delay) / tau + 1e-9))  # the command acting at t_j (< 0: none yet)
        still = all(abs(c) <= disk.static_friction for c in commands[max(acting, 0):])
        if v == 0.0 and abs(u) <= disk.static_friction and still and (control.kd == 0.0 or seen_prev in (None, seen)):
            xs[j:], vs[j:] = x, 0.0
            break
        seen_prev = seen
        if j < n - 1:
            # the switching instant inside [t_j, t_{j+1}): where the next command starts to act
            cut = (delay - np.floor(delay / tau + 1e-9) * tau) if delay > 0 else 0.0
            if cut <= 1e-9 * tau:  # no switch inside: one torque over the interval
                x, v = ode_interval(x, v, torque_at(t_j + 0.5 * tau), tau, disk, **solver)
            else:
                x, v = ode_interval(x, v, torque_at(t_j + 0.5 * cut), cut, disk, **solver)
                x, v = ode_interval(x, v, torque_at(t_j + cut + 0.5 * (tau - cut)), tau - cut, disk, **solver)
    return ts, xs, vs
