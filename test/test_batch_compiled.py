"""The compiled batch kernel is the scalar simulator bit for bit, and agrees with the numpy reference."""

from __future__ import annotations

import numpy as np
import pytest

from sdfric_ros.core import batch_compiled
from sdfric_ros.core.batch import BATCH_OUTCOMES, REST, simulate_batch
from sdfric_ros.core.errors import ParameterError
from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState
from sdfric_ros.core.simulator import simulate


def _random_cells(seed: int, n: int) -> dict[str, np.ndarray]:
    """Random disks and loops with every extension mixed in (about half the cells each), b = 0 included."""
    rng = np.random.default_rng(seed)
    half = lambda: rng.random(n) < 0.5  # noqa: E731
    fc = 1.05e-2 * rng.uniform(0.3, 2, n)
    tau = rng.uniform(2e-4, 3e-3, n)
    b = 1e-4 * rng.uniform(0, 2, n)
    b[: n // 10] = 0.0
    return dict(m=7.58e-5 * rng.uniform(0.5, 2, n), b=b, fc=fc, fs=fc * np.where(half(), 1.0, rng.uniform(1, 1.5, n)),
                tau=tau, kp=rng.uniform(0.05, 1.2, n), kd=np.where(half(), 0.0, rng.uniform(0, 2e-4, n)),
                delay=np.where(half(), 0.0, rng.uniform(0, 2.5, n)) * tau,
                q=np.where(half(), 0.0, 10 ** rng.uniform(-5, -3, n)), x0=rng.uniform(-0.8, 0.8, n),
                v0=np.where(rng.random(n) < 0.7, 0.0, rng.uniform(-5, 5, n)), xd=rng.uniform(-0.1, 0.1, n))


def _batch(c: dict[str, np.ndarray], duration: float, **kw):
    return simulate_batch(c["m"], c["b"], c["fc"], c["tau"], c["kp"], c["x0"], c["v0"], duration=duration,
                          setpoint=c["xd"], static_friction=c["fs"], kd=c["kd"], input_delay=c["delay"],
                          position_quantum=c["q"], **kw)


def test_outcome_codes_agree_with_the_contract():
    assert [o.code for o in BATCH_OUTCOMES] == [batch_compiled.REST, batch_compiled.GROWING, batch_compiled.UNDECIDED]


@pytest.mark.parametrize("seed", [3, 11])
def test_every_cell_is_the_scalar_simulator_bit_for_bit(seed):
    cells = _random_cells(seed, 120)
    res = _batch(cells, 1.5, record=True, stop_growing=False)
    for i in range(120):
        disk = DiskParameters(cells["m"][i], cells["b"][i], cells["fc"][i], static_friction=cells["fs"][i])
        control = ControlParameters(cells["tau"][i], cells["kp"][i], setpoint=cells["xd"][i], kd=cells["kd"][i],
                                    input_delay=cells["delay"][i], position_quantum=cells["q"][i])
        run = simulate(disk, control, InitialState(cells["x0"][i], cells["v0"][i]), 1.5)
        n = run.n_samples
        x, v = res.x[i, :n], res.v[i, :n]
        assert np.array_equal(x, run.x) and np.array_equal(v, run.v), i
        assert np.all(np.isnan(res.x[i, n:])) or not run.diverged
        assert (res.outcome[i] == REST) == run.at_rest, i
        if run.at_rest:
            assert res.t_rest[i] == run.t_rest, i
        assert res.n_reversals[i] == run.n_reversals or run.diverged, i


def test_the_numpy_reference_agrees_to_rounding():
    cells = _random_cells(5, 400)
    fast, ref = _batch(cells, 2.0), _batch(cells, 2.0, kernel="numpy")
    assert np.array_equal(fast.outcome, ref.outcome)
    assert np.array_equal(fast.n_samples, ref.n_samples)
    settled = fast.outcome == REST
    assert np.array_equal(np.isnan(fast.t_rest), np.isnan(ref.t_rest))
    assert np.allclose(fast.t_rest[settled], ref.t_rest[settled], rtol=0, atol=1e-12)
    assert np.allclose(fast.x_final[settled], ref.x_final[settled], rtol=0, atol=1e-12)


def test_progress_rises_to_one_and_a_raise_in_it_stops_the_run():
    cells = _random_cells(7, 300)
    seen: list[float] = []
    _batch(cells, 0.5, progress=seen.append)
    assert seen == sorted(seen) and seen[-1] == 1.0 and 50 <= len(seen) <= 102

    class Stop(Exception):
        pass

    def stop(fraction: float) -> None:
        if fraction > 0.3:
            raise Stop
    with pytest.raises(Stop):
        _batch(cells, 0.5, progress=stop)


def test_an_unknown_kernel_is_refused():
    with pytest.raises(ParameterError, match="kernel = 'fortran'"):
        simulate_batch(1.0, 0.0, 0.0, 1e-3, 0.1, 0.1, duration=1.0, kernel="fortran")


def test_the_first_half_cycle_amplitudes_are_the_scalar_runs_extrema():
    cells = _random_cells(13, 60)
    res = _batch(cells, 1.0, amplitudes=6, stop_growing=False)
    assert res.amplitudes.shape == (60, 6)
    from sdfric_ros.core.simulator import REVERSAL, STICK
    for i in range(60):
        disk = DiskParameters(cells["m"][i], cells["b"][i], cells["fc"][i], static_friction=cells["fs"][i])
        control = ControlParameters(cells["tau"][i], cells["kp"][i], setpoint=cells["xd"][i], kd=cells["kd"][i],
                                    input_delay=cells["delay"][i], position_quantum=cells["q"][i])
        run = simulate(disk, control, InitialState(cells["x0"][i], cells["v0"][i]), 1.0)
        expect = [abs(e.x - cells["xd"][i]) for e in run.events if e.kind in (REVERSAL, STICK)]
        if cells["v0"][i] == 0.0:
            expect.insert(0, abs(cells["x0"][i] - cells["xd"][i]))
        got = res.amplitudes[i]
        k = min(6, len(expect))
        assert np.array_equal(got[:k], expect[:k]) and np.all(np.isnan(got[k:])), i
    with pytest.raises(ParameterError, match="amplitudes = 3 needs kernel"):
        _batch(cells, 1.0, amplitudes=3, kernel="numpy")


def test_any_number_of_threads_gives_the_same_result():
    cells = _random_cells(17, 500)
    one, two = _batch(cells, 1.0, threads=1), _batch(cells, 1.0, threads=2)
    for name in ("outcome", "t_rest", "x_final", "v_final", "n_samples", "n_reversals", "max_amplitude"):
        assert np.array_equal(getattr(one, name), getattr(two, name), equal_nan=name != "outcome"), name
    with pytest.raises(ParameterError, match="threads = 0 is out of range"):
        _batch(cells, 1.0, threads=0)
