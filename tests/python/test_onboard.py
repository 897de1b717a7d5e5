"""tvset.Onboard, the supervised controller fed measured states.

* Without obstacles its control is eq 11 (the numpy implementation of numpy_reference) at the
  formation target around the leader's path: ``hold="sample"`` at the measured state,
  ``hold="mean"`` RK4's weighted mean along the model's prediction.
* In a zero-order-hold loop on the paper preset no follower crosses an ellipse by more than
  the hold's O(dt³), judged on each period's parabola, the formation is held at the end, and
  the event sequence is the simulator's.
* Bad input raises, naming the argument, before anything changes.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import numpy_reference as ref
import tvset


def without_obstacles(scenario: tvset.Scenario) -> tvset.Scenario:
    d = scenario.to_dict()
    d["obstacles"] = []
    return tvset.Scenario.from_dict(d)


def targets_at(scenario: tvset.Scenario, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq 28's targets p, their rates ṗ and the feed-forward u_e at t, one row per follower."""
    k = scenario.leader_path(t)
    off = scenario.offsets
    p = np.column_stack([k[0] + off[:, 0], k[1] + off[:, 1], np.full(len(off), k[2]), np.full(len(off), k[3])])
    pd = np.tile(k[2:6], (len(off), 1))
    return p, pd, np.tile(k[4:6], (len(off), 1))


def eq11(scenario: tvset.Scenario, x: np.ndarray, t: float) -> np.ndarray:
    c = scenario.controller
    p, pd, ue = targets_at(scenario, t)
    return ref.control_terms(c["gamma"], c["c0"], x, p, pd, ue)[0]


states = st.lists(
    st.tuples(*[st.floats(-30, 30, allow_nan=False)] * 2, *[st.floats(-3, 3, allow_nan=False)] * 2),
    min_size=2,
    max_size=2,
).map(np.array)


@given(x0=states, x1=states, ticks=st.integers(0, 40))
def test_without_obstacles_the_control_is_eq11_at_the_formation_target(x0, x1, ticks):
    s = without_obstacles(tvset.Scenario.paper())
    dt = 0.01
    sample = tvset.Onboard(s, dt=dt, hold="sample")
    mean = tvset.Onboard(s, dt=dt)
    for _ in range(ticks):
        sample.control(x0)
        mean.control(x0)
    t = ticks * dt
    u = sample.control(x1)
    np.testing.assert_allclose(u, eq11(s, x1, t), rtol=1e-10, atol=1e-10)
    # The mean: RK4's stages from x1 with eq 11 at the stage targets (t, t + dt/2, t + dt).
    u1 = eq11(s, x1, t)

    def f(x, u):
        return np.column_stack([x[:, 2:], u])

    x2 = x1 + dt / 2 * f(x1, u1)
    u2 = eq11(s, x2, t + dt / 2)
    x3 = x1 + dt / 2 * f(x2, u2)
    u3 = eq11(s, x3, t + dt / 2)
    x4 = x1 + dt * f(x3, u3)
    u4 = eq11(s, x4, t + dt)
    np.testing.assert_allclose(mean.control(x1), (u1 + 2 * u2 + 2 * u3 + u4) / 6, rtol=1e-10, atol=1e-10)
    assert sample.ticks == mean.ticks == ticks + 1


def parabola_min_levels(ellipse: tvset.Ellipse, x: np.ndarray, u: np.ndarray, dt: float) -> float:
    """The lowest level of ``ellipse`` along every follower's period p + v τ + u τ²/2."""
    tau = np.linspace(0.0, dt, 33)[:, None, None]
    pts = x[None, :, :2] + x[None, :, 2:] * tau + 0.5 * u[None] * tau**2
    return float(np.min(ellipse.level(pts.reshape(-1, 2))))


@pytest.mark.parametrize("dt", [0.01, 0.02])
def test_a_zero_order_hold_loop_on_the_paper_preset_stays_out_and_holds_the_formation(dt):
    s = tvset.Scenario.paper()
    ctrl = tvset.Onboard(s, dt=dt)
    x = s.initial_states.copy()
    ellipses = s.ellipses
    lowest = np.inf
    events = []
    for _ in range(round(80.0 / dt)):
        u = ctrl.control(x)
        events += ctrl.events
        lowest = min(lowest, *(parabola_min_levels(e, x, u, dt) for e in ellipses))
        x[:, :2] += x[:, 2:] * dt + 0.5 * u * dt**2
        x[:, 2:] += u * dt
    # The hold's position differs from the simulator's step by O(dt³) (tests/onboard.rs).
    assert lowest >= -50 * dt**3, lowest
    ctrl.control(x)
    assert np.max(np.abs(x - ctrl.targets[:, :4])) < 1e-5
    run = tvset.simulate(s, dt=dt, record_every=0)
    simulated = run.events
    key = [(e["vehicle"], e["kind"], e["obstacle"]) for e in events]
    assert key == [(e["vehicle"], e["kind"], e["obstacle"]) for e in simulated]
    # Detections and cycles reached at the same times as in the simulator (to a step).
    for a, b in zip(events, simulated):
        if a["kind"] in ("detected", "reached_cycle"):
            assert abs(a["t"] - b["t"]) <= dt + 1e-9, (a, b)
    # The switches and blocked flags, leader first as in a SimResult (and as modes): the same.
    assert ctrl.switches.shape == ctrl.blocked.shape == ctrl.modes.shape == (3,)
    assert ctrl.switches.tolist() == run.switches.tolist() and ctrl.switches[1:].tolist() == [4, 8]
    assert ctrl.blocked.tolist() == run.blocked.tolist() == [False, False, False]


def test_the_leaders_switches_and_blocked_flag_are_the_simulators():
    # The paper's rules leave the leader orbiting obstacle 2: flagged blocked at t = 83.03, by
    # Onboard at the same call as in the simulator (the virtual leader does not depend on the
    # followers' states, here fed as their own targets).
    s = tvset.Scenario.paper()
    ctrl = tvset.Onboard(s, policy="paper")
    run = tvset.simulate(s, t_end=90.0, policy="paper", record_every=0)
    (flagged,) = [e["t"] for e in run.events if e["vehicle"] == "leader" and e["kind"] == "blocked"]
    x = s.initial_states.copy()
    blocked_at = None
    for _ in range(9000):
        t = ctrl.t
        ctrl.control(x)
        x = ctrl.targets[:, :4].copy()
        if blocked_at is None and ctrl.blocked[0]:
            blocked_at = t
    assert blocked_at == pytest.approx(flagged, abs=1e-9) and run.blocked[0]
    assert ctrl.switches[0] == run.switches[0] > 0


@pytest.mark.parametrize("off", [0.0, 1e-12, 0.5])
def test_a_follower_measured_inside_an_ellipse_later_on_detects_it_except_at_its_centre(off):
    # After the first call (which refuses a start inside), a follower measured inside obstacle
    # 0 and approaching it detects it and plans onto its cycle. At the very centre the level's
    # gradient vanishes: no motion approaches, nothing is detected, and the follower goes on
    # toward its target (out of the ellipse). Planning onto the cycle from there would hold it
    # at the cycle field's fixed point, never turning, never flagged.
    s = tvset.Scenario.paper()
    c = tvset.Onboard(s)
    x = s.initial_states.copy()
    c.control(x)
    centre = s.ellipses[0].center
    x[0, :2] = centre + off
    u = c.control(x)
    assert np.isfinite(u).all()
    events = [(e["vehicle"], e["kind"], e["obstacle"]) for e in c.events]
    if off == 0.0:
        assert events == [] and tvset.MODE_NAMES[c.modes[1]] == "nominal"
    else:
        assert events == [(0, "detected", 0)] and tvset.MODE_NAMES[c.modes[1]] != "nominal"


def test_a_leader_leaving_the_range_within_the_look_ahead_is_a_simulation_error_at_construction():
    # Onboard plans the leader's reference the look-ahead ahead (6 s) when it is built: a path
    # that leaves the simulator's range by then is reported there, with the time.
    d = tvset.Scenario.paper().to_dict()
    d["leader"]["path"] = {"kind": "line", "start": [0.0, 0.0], "velocity": [5e99, 0.0]}
    s = tvset.Scenario.from_dict(d)  # within the range at t = 0: a valid scenario
    with pytest.raises(tvset.SimulationError, match=r"diverged at t = 2\.01.*: leader has reference"):
        tvset.Onboard(s)


def test_the_sampled_law_held_lags_a_short_transition():
    """``hold="sample"`` at dt = 0.02 crosses its ellipse by far more than the mean's bound."""
    s = tvset.Scenario.paper()
    dt = 0.02
    ctrl = tvset.Onboard(s, dt=dt, hold="sample")
    x = s.initial_states.copy()
    lowest = np.inf
    for _ in range(200):
        u = ctrl.control(x)
        lowest = min(lowest, *(parabola_min_levels(e, x, u, dt) for e in s.ellipses))
        x[:, :2] += x[:, 2:] * dt + 0.5 * u * dt**2
        x[:, 2:] += u * dt
    assert lowest < -1e-3


def test_attributes_before_and_after_a_call():
    s = tvset.Scenario.paper()
    c = tvset.Onboard(s, policy="paper", hold="sample")
    assert repr(c) == "Onboard(followers=2, dt=0.01, policy='paper', hold='sample', t=0.0)"
    assert (c.n_followers, c.dt, c.ticks, c.t, c.policy, c.hold) == (2, 0.01, 0, 0.0, "paper", "sample")
    assert c.modes.dtype == np.uint8 and c.modes.tolist() == [0, 0, 0]
    assert c.mode_obstacles.dtype == np.int32 and c.mode_obstacles.tolist() == [-1, -1, -1]
    np.testing.assert_array_equal(c.leader, s.leader_path(0.0))
    assert c.targets.shape == (2, 6) and not c.targets.any()
    assert c.switches.dtype == np.uint32 and c.blocked.dtype == np.bool_
    assert c.switches.tolist() == [0, 0, 0] and c.blocked.tolist() == [False, False, False]
    assert c.events == []
    u = c.control(s.initial_states)
    assert u.shape == (2, 2) and u.dtype == np.float64
    # The first target is eq 28's around the leader at t = 0.
    p, pd, ue = targets_at(s, 0.0)
    np.testing.assert_array_equal(c.targets, np.column_stack([p, ue]))
    assert c.t == 0.01 and c.ticks == 1


def test_bad_input_is_rejected_by_name_before_anything_changes():
    s = tvset.Scenario.paper()
    x = s.initial_states
    c = tvset.Onboard(s)
    with pytest.raises(ValueError, match=r"states must have shape \(2, 4\)"):
        c.control(x[:1])
    with pytest.raises(ValueError, match=r"accelerations must have shape \(2, 2\)"):
        c.control(x, np.zeros(2))
    bad = x.copy()
    bad[1, 2] = np.nan
    with pytest.raises(tvset.InvalidParameterError, match=r"states\[1, 2\]"):
        c.control(bad)
    bad[1, 2] = 1e101
    with pytest.raises(tvset.InvalidParameterError, match=r"states\[1, 2\]` = 1e101"):
        c.control(bad)
    with pytest.raises(tvset.InvalidParameterError, match=r"accelerations\[0, 1\]"):
        c.control(x, [[0.0, np.inf], [0.0, 0.0]])
    inside = x.copy()
    inside[0, :2] = [-15.0, 0.0]
    with pytest.raises(tvset.ScenarioError, match="follower 0 starts inside"):
        c.control(inside)
    with pytest.raises(TypeError):
        c.control("states")
    assert c.ticks == 0
    fresh = tvset.Onboard(s)
    for _ in range(50):
        np.testing.assert_array_equal(c.control(x), fresh.control(x))
    with pytest.raises(tvset.InvalidParameterError, match="hold"):
        tvset.Onboard(s, hold="zoh")
    with pytest.raises(tvset.InvalidParameterError, match="policy"):
        tvset.Onboard(s, policy="fast")
    with pytest.raises(tvset.InvalidParameterError, match="dt"):
        tvset.Onboard(s, dt=0.0)
    with pytest.raises(tvset.InvalidParameterError, match="dt"):
        tvset.Onboard(s, dt=1e-12)  # the look-ahead ring would not fit in memory
    with pytest.raises(TypeError, match="scenario must be a tvset.Scenario"):
        tvset.Onboard({"followers": []})


def test_a_divergence_is_raised_again_by_every_later_call():
    s = tvset.Scenario.paper()
    c = tvset.Onboard(s)
    x = np.array([[9e99, 9e99, 9e99, 9e99], [-1.0, -10.0, 3.0, -2.0]])
    with pytest.raises(tvset.SimulationError, match="follower 0 has control") as first:
        c.control(x)
    # Whatever the next call's arguments, good or bad, the same error.
    for again in (s.initial_states, np.zeros(3), x):
        with pytest.raises(tvset.SimulationError) as err:
            c.control(again)
        assert str(err.value) == str(first.value)
