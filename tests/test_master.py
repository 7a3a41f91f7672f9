"""The master's semantics on purpose-built loops, with closed-form answers.

Loops (``tests/ssp``):

* ``feedback``: gain k = -2 around a forward-Euler integrator, x0 = 1.5, h = 0.01.
  Gauss-Seidel (gain before integrator, no delay): x_n = x0 (1 + k h)^n.
  Jacobi (one sample of delay): x_{n+1} = x_n + k h x_{n-1}, x_1 = (1 + k h) x0,
  i.e. x_n = A z1^n + B z2^n with z^2 - z - k h = 0.
* ``chain``: ramp -> g1 -> (x2 + 1) -> g2 -> integrator, listed in reverse order.
* ``multirate``: ramp -> gain -> counter stepping every 5 base steps.
* ``walk``: a seeded random walk with numpy state.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from aicosim.errors import UserError
from aicosim.loading import load_system
from aicosim.ordering import gauss_seidel_order
from aicosim.stepping import Execution, simulate


def test_feedback_gauss_seidel_is_exact_geometric(test_build):
    r = simulate(test_build.ssps["feedback"])
    n = np.arange(len(r))
    k, h, x0 = -2.0, 0.01, 1.5
    assert len(r) == 101
    np.testing.assert_allclose(r["time"], n * h, rtol=0, atol=1e-15)
    np.testing.assert_allclose(r["integrator.x"], x0 * (1 + k * h) ** n, rtol=1e-13)
    # the gain output is k x at the same sample (no delay in Gauss-Seidel)
    np.testing.assert_allclose(r["gain.y"][1:], k * r["integrator.x"][:-1], rtol=1e-13)


def test_feedback_jacobi_matches_delayed_recurrence_closed_form(test_build):
    r = simulate(test_build.ssps["feedback"], algorithm="jacobi")
    k, h, x0 = -2.0, 0.01, 1.5
    disc = math.sqrt(1 + 4 * k * h)
    z1, z2 = (1 + disc) / 2, (1 - disc) / 2
    # x_0 = x0, x_1 = (1 + k h) x0
    B = ((1 + k * h) * x0 - z1 * x0) / (z2 - z1)
    A = x0 - B
    n = np.arange(len(r))
    np.testing.assert_allclose(r["integrator.x"], A * z1 ** n + B * z2 ** n, rtol=1e-12)
    gs = simulate(test_build.ssps["feedback"])
    assert abs(r["integrator.x"][-1] - gs["integrator.x"][-1]) > 1e-3   # the delay is visible


def test_gauss_seidel_orders_by_dependencies_not_by_ssd_order(test_build):
    with load_system(test_build.ssps["chain"]) as system:
        order = gauss_seidel_order(system)
        assert [c.name for c in system.components] == ["integrator", "g2", "g1", "ramp"]
        assert order.index("g1") < order.index("g2") < order.index("integrator")
    r = simulate(test_build.ssps["chain"])
    t = r["time"]
    # ramp(t) = 2 t; g1 reads ramp(t_k) in step k and its output is held to the row t_k+1
    ramp_prev = 2.0 * (t[1:] - 0.01)
    np.testing.assert_allclose(r["g1.y"][1:], 4.0 * ramp_prev, rtol=1e-12, atol=1e-15)
    # linear transformation factor 2, offset 1 on g1.y -> g2.u, same sample
    np.testing.assert_allclose(r["g2.u"], 2.0 * r["g1.y"] + 1.0, rtol=1e-12)
    np.testing.assert_allclose(r["integrator.u"], 0.5 * r["g2.u"], rtol=1e-12)
    # integrator: x(t_k+1) = x(t_k) + h u_k
    np.testing.assert_allclose(np.diff(r["integrator.x"]), 0.01 * r["integrator.u"][1:], rtol=1e-11, atol=1e-15)


def test_multirate_steps_and_sampling(test_build):
    gs = simulate(test_build.ssps["multirate"])
    jac = simulate(test_build.ssps["multirate"], algorithm="jacobi")
    for r in (gs, jac):
        assert r["counter.n"][-1] == 20                       # 1 s / 50 ms
        np.testing.assert_allclose(r["counter.h_last"][-1], 0.05, rtol=1e-14)
        np.testing.assert_allclose(r["counter.t_last"][-1], 0.95, rtol=1e-14)
    # Gauss-Seidel: the counter sees the gain's value at its own step time, 3 * t
    np.testing.assert_allclose(gs["counter.u_seen"][-1], 3 * 0.95, rtol=1e-13)
    # Jacobi: one base step of delay through the feedthrough gain, 3 * (t - h)
    np.testing.assert_allclose(jac["counter.u_seen"][-1], 3 * 0.94, rtol=1e-13)
    # between its steps the slow counter's outputs are held
    held = gs["counter.n"][(gs["time"] > 0.501) & (gs["time"] < 0.549)]
    assert np.all(held == held[0])


def test_parameter_bindings_inline_ssv_and_overrides(test_build):
    ssp = test_build.ssps["feedback"]
    with load_system(ssp) as system:
        assert system.component("gain").values["k"][0] == -2.0           # inline binding
        assert system.component("integrator").values["x0"][0] == 1.5     # .ssv binding
    r = simulate(ssp, overrides=["integrator.x0=3.0", "gain.k=-1"])
    n = np.arange(len(r))
    np.testing.assert_allclose(r["integrator.x"], 3.0 * (1 - 0.01) ** n, rtol=1e-13)


def test_bit_identical_reruns_and_seed_is_a_parameter(test_build):
    ssp = test_build.ssps["walk"]
    a = simulate(ssp)
    b = simulate(ssp)
    assert a.tobytes() == b.tobytes()
    c = simulate(ssp, overrides=["walk.seed=8"])
    assert not np.array_equal(a["walk.x[1]"], c["walk.x[1]"])


def test_fmu_state_round_trip_reproduces_the_later_trajectory_exactly(test_build):
    with load_system(test_build.ssps["walk"]) as system, Execution(system) as ex:
        ex.advance(50)
        snap = ex.save()
        ex.advance(80)
        first = ex.result()[51:]
        ex.restore(snap)
        assert ex.tick == 50
        ex.advance(80)
        second = ex.result()[51:]
        ex.restore(snap)      # a snapshot can be restored twice
        ex.advance(80)
        third = ex.result()[51:]
        ex.free(snap)
    assert len(first) == 80
    assert first.tobytes() == second.tobytes() == third.tobytes()
    # and the random state really mattered: the walk is not a function of time alone
    assert np.std(np.diff(first["walk.x[1]"])) > 0.1


@pytest.mark.parametrize("clock", ["nanoseconds", "float", "accumulate"])
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_rollback_returns_to_the_same_time_with_every_clock(test_build, clock, algorithm):
    """After restore the FMUs see the times of the first pass again (the ramp's y is slope * t);
    with clock="accumulate" the summed time used to continue from where the run had got to."""
    with load_system(test_build.ssps["walk"]) as system, \
            Execution(system, algorithm=algorithm, clock=clock) as ex:
        ex.advance(50)
        snap = ex.save()
        ex.advance(30)
        first = ex.result()[51:]
        ex.restore(snap)
        ex.advance(30)
        second = ex.result()[51:]
        ex.free(snap)
    with load_system(test_build.ssps["walk"]) as system, \
            Execution(system, algorithm=algorithm, clock=clock) as ex:
        ex.advance(80)
        straight = ex.result()[51:]
    assert len(first) == 30
    assert first.tobytes() == second.tobytes() == straight.tobytes()


def test_record_patterns_select_columns(test_build):
    r = simulate(test_build.ssps["walk"], record=["walk.x[*]"])
    assert r.dtype.names == ("time", "walk.x[1]", "walk.x[2]", "walk.x[3]")
    with pytest.raises(UserError, match="matches no Real input or output"):
        simulate(test_build.ssps["walk"], record=["nothing.*"])


def test_nonfinite_output_stops_the_run_with_results_so_far(test_build, loop_dir):
    from aicosim.errors import SimulationError
    from aicosim.ssdwrite import Comp

    folder = loop_dir("nan", [Comp("ramp", "TestRamp", [], ["y"], {"fault": 1, "fault_time": 0.5}),
                              Comp("gain", "TestGain", ["u"], ["y"])], [("ramp.y", "gain.u")])
    with pytest.raises(SimulationError) as info:
        simulate(folder)
    e = info.value
    assert e.component == "ramp" and e.variable == "y"
    assert e.time == pytest.approx(0.5)
    assert "ramp.y became nan at t = 0.5" in str(e)
    assert len(e.result) == 50 and np.isfinite(e.result["ramp.y"]).all()


@pytest.mark.parametrize("loop", ["feedback", "multirate", "chain", "walk"])
def test_libcosim_runs_each_test_ssp_like_our_jacobi(test_build, loop):
    from cosim_harness import compare_with_libcosim

    worst = compare_with_libcosim(test_build.ssps[loop], rtol=1e-12)
    assert worst and max(worst.values()) <= 1e-12


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_results_do_not_depend_on_the_order_of_components_in_the_ssd(loop_dir, algorithm):
    """State outputs are latched at the start of a step, so only feedthrough fixes the order.

    Three components with state outputs reading each other in a ring (a ramp, a random
    walk, an integrator) plus a gain: every permutation of the SSD gives the same run.
    """
    import itertools

    from aicosim.ssdwrite import Comp

    comps = {"ramp": Comp("ramp", "TestRamp", [], ["y"]),
             "walk": Comp("walk", "TestWalk", ["u"], ["x[1]", "x[2]", "x[3]"], {"seed": 3}),
             "gain": Comp("gain", "TestGain", ["u"], ["y"], {"k": -0.5}),
             "integ": Comp("integ", "TestIntegrator", ["u"], ["x"], {"x0": 1.0})}
    conns = [("ramp.y", "walk.u"), ("walk.x[1]", "gain.u"), ("gain.y", "integ.u")]
    runs = []
    for i, perm in enumerate(itertools.permutations(comps)):
        if i % 5:                          # 5 of the 24 orders are enough
            continue
        folder = loop_dir(f"perm{i}", [comps[n] for n in perm], conns)
        r = simulate(folder, algorithm=algorithm, record=["ramp.y", "walk.x[1]", "gain.y", "integ.x"])
        runs.append(r)
    assert len(runs) == 5
    assert all(r.tobytes() == runs[0].tobytes() for r in runs)
    # and the semantics: the walk reads ramp(t_k) at step k whatever the order
    if algorithm == "gauss-seidel":
        np.testing.assert_allclose(runs[0]["gain.y"][1:], -0.5 * runs[0]["walk.x[1]"][:-1], rtol=1e-15)
