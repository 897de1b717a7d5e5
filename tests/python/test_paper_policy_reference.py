"""tvset.simulate(..., policy="paper") against the independent scalar reference
``paper_policy_reference.py``, bit for bit: the paper preset, and perturbed paper scenarios.

"Bit for bit" covers everything both record at every step: times, follower states, controls,
the leader's reference, modes and mode obstacles (compared by their bits, so ``-0.0 != 0.0``),
and the event log (times, vehicles, kinds and obstacles, exactly and in order).
"""

from __future__ import annotations

import copy

import pytest
from hypothesis import HealthCheck, Phase, assume, given, settings
from hypothesis import strategies as st

import paper_policy_reference as ppr
import tvset
from strategies import reals


def run_both(scenario: dict, t_end: float, dt: float):
    """The reference and tvset on the same scenario. The reference reads the values tvset holds
    (``from_dict(...).to_dict()``), so that no parsing step can make them differ."""
    s = tvset.Scenario.from_dict(scenario)
    ours = ppr.simulate_paper_policy(s.to_dict(), t_end=t_end, dt=dt)
    theirs = tvset.simulate(s, t_end=t_end, dt=dt, policy="paper", record_every=1)
    return ours, theirs


def assert_identical(ours, theirs, what: str):
    diff = ppr.first_difference(ours, theirs)
    assert diff is None, f"{what}: the reference and tvset differ: {diff}"


# --------------------------------------------------------------------------- the paper preset
def test_preset_dict_is_the_paper_preset():
    assert ppr.PAPER_SCENARIO == tvset.Scenario.paper().to_dict()


def test_paper_preset_bit_for_bit():
    """The paper preset, dt = 0.01, t ∈ [0, 80]: 8,001 records and 357 events, identical."""
    ours, theirs = run_both(tvset.Scenario.paper().to_dict(), 80.0, 0.01)
    assert len(theirs.t) == 8001
    assert len(theirs.events) == 357  # the paper policy's chattering (SPEC §6)
    assert_identical(ours, theirs, "paper preset, dt = 0.01, t_end = 80")


def test_unsupported_features_raise():
    d = tvset.Scenario.paper().to_dict()
    w = copy.deepcopy(d)
    w["leader"]["path"] = {"kind": "waypoints", "times": [0.0, 10.0], "points": [[0.0, 0.0], [10.0, 0.0]]}
    with pytest.raises(NotImplementedError, match="waypoints"):
        ppr.simulate_paper_policy(w, t_end=1.0, dt=0.01)
    for extra in ({"omega": 0.5, "direction": "auto"}, {"speed": 1.0}):
        a = copy.deepcopy(d)
        o = a["obstacles"][0]
        del o["omega"]
        o.update(extra)
        with pytest.raises(NotImplementedError, match="auto"):
            ppr.simulate_paper_policy(a, t_end=1.0, dt=0.01)


# --------------------------------------------------------------------------- perturbed scenarios
# Per example at most MAX_FOLLOWER_STEPS follower-steps (steps times followers): the reference
# takes about 0.1 ms for each, so an example costs at most about 0.4 s.
MAX_FOLLOWER_STEPS = 4000


def _start_outside(ellipses, x, y):
    """Pushes a start position radially out of every obstacle it is inside (or on), away from
    that obstacle's centre: tvset rejects a vehicle that starts inside an avoidance ellipse."""
    for _ in range(100):
        inside = [e for e in ellipses if e.level(x, y) <= 0.05]
        if not inside:
            return x, y
        e = inside[0]
        x, y = e.xc + 1.25 * (x - e.xc), e.yc + 1.25 * (y - e.yc)
    return x, y


@st.composite
def perturbed_paper_scenarios(draw):
    """The paper preset with everything jittered: (scenario dict, t_end, dt).

    * leader: the sinusoid (origin ±1, speed 1 ± 0.2, amplitude 2 ± 1, frequency 0.3 ± 0.1) or,
      one time in four, a line from near the origin at about (1, 0);
    * the paper's two followers (offsets ±1, start positions ±1.5, velocities ±0.5) and up to
      two more behind the leader, or one time in four three or six more (tvset steps idle
      followers in vectors whose code path depends on q: one pair for q <= 2, the portable
      lanes for q <= 4, compiler-vectorised loops for larger q on AVX2/AVX-512);
    * γ ∈ [0.05, 1], c0 ∈ [0.05, 1];
    * the paper's three obstacles with centres ±1, semi-axes ×[0.75, 1.25], tilts ±0.4, ω of
      either sign with |ω| ×[0.5, 1.5], written as a signed ``omega``, as a magnitude with
      ``direction``, or as a ``speed`` with ``direction``; each half the time, one more
      across the first follower's path (met at about t = 12) and one on the leader's path
      (met at about t = 3, so that the leader's transitions in and out happen in short runs);
    * safety level k ∈ [0.5, 1.5], T_in ∈ [0.5, 1.5], T_out ∈ [1, 3], max_revolutions ∈
      [0.25, 3] (so that "blocked" events happen);
    * dt ∈ {0.005, 0.01, 0.02}; t_end up to 30, and at most ``MAX_FOLLOWER_STEPS`` steps times
      followers (from 5 s or half that budget on).
    """
    d = tvset.Scenario.paper().to_dict()
    j = lambda v, r: v + draw(reals(-r, r))  # noqa: E731

    if draw(st.sampled_from(["sinusoid", "sinusoid", "sinusoid", "line"])) == "sinusoid":
        d["leader"]["path"] = {"kind": "sinusoid", "origin": [j(0.0, 1.0), j(0.0, 1.0)],
                               "speed": j(1.0, 0.2), "amplitude": j(2.0, 1.0), "frequency": j(0.3, 0.1)}
    else:
        d["leader"]["path"] = {"kind": "line", "start": [j(0.0, 1.0), j(0.0, 1.0)],
                               "velocity": [j(1.0, 0.2), j(0.0, 0.15)]}
    start = ppr.leader_path(d["leader"]["path"]).sample(0.0)

    d["controller"] = {"gamma": draw(reals(0.05, 1.0)), "c0": draw(reals(0.05, 1.0))}

    obstacles = []
    specs = list(d["obstacles"])
    if draw(st.booleans()):  # across the first follower's path (met at about t = 12)
        specs.append({"center": [9.0, 6.5], "a": 1.5, "b": 1.5, "phi": 0.0, "omega": 0.5})
    if draw(st.booleans()):  # on the leader's path (met at about t = 3), then on the followers'
        specs.append({"center": [6.0, 1.0], "a": 1.5, "b": 2.0, "phi": 0.0, "omega": 0.3})
    for o in specs:
        c = [j(o["center"][0], 1.0), j(o["center"][1], 1.0)]
        a = o["a"] * draw(reals(0.75, 1.25))
        b = o["b"] * draw(reals(0.75, 1.25))
        phi = j(o["phi"], 0.4)
        rate = abs(o["omega"]) * draw(reals(0.5, 1.5))
        sign = draw(st.sampled_from([-1.0, 1.0]))
        spec = {"center": c, "a": a, "b": b, "phi": phi}
        form = draw(st.sampled_from(["signed", "direction", "speed"]))
        if form == "signed":
            spec["omega"] = sign * rate
        elif form == "direction":
            spec.update(omega=rate, direction="ccw" if sign > 0 else "cw")
        else:  # a mean speed along the cycle (tvset turns it into ω = 2π v / perimeter)
            spec.update(speed=rate * 0.5 * (a + b), direction="ccw" if sign > 0 else "cw")
        obstacles.append(spec)
    d["obstacles"] = obstacles
    ellipses = [ppr.Ellipse(o["center"][0], o["center"][1], o["a"], o["b"], o["phi"]) for o in obstacles]

    followers = []
    for f in d["followers"]:
        off = [j(f["offset"][0], 1.0), j(f["offset"][1], 1.0)]
        x0, y0, vx, vy = f["initial_state"]
        x, y = _start_outside(ellipses, j(x0, 1.5), j(y0, 1.5))
        followers.append({"offset": off, "initial_state": [x, y, j(vx, 0.5), j(vy, 0.5)]})
    n_extra = draw(st.sampled_from([0, 1, 2, 0, 1, 2, 3, 6]))
    for _ in range(n_extra):
        off = [draw(reals(-16.0, -3.0)), draw(reals(-9.0, 9.0))]
        x, y = _start_outside(ellipses, j(start[0] + off[0], 2.0), j(start[1] + off[1], 2.0))
        followers.append({"offset": off, "initial_state": [x, y, j(1.0, 0.5), j(0.0, 0.5)]})
    d["followers"] = followers

    d["avoidance"].update(safety_level=draw(reals(0.5, 1.5)), transition_in=draw(reals(0.5, 1.5)),
                          transition_out=draw(reals(1.0, 3.0)), max_revolutions=draw(reals(0.25, 3.0)))
    dt = draw(st.sampled_from([0.005, 0.01, 0.02]))
    max_steps = MAX_FOLLOWER_STEPS // len(followers)
    t_end = draw(reals(min(5.0, 0.5 * max_steps * dt), min(30.0, max_steps * dt)))
    return d, t_end, dt


# No shrinking: an example costs up to 0.4 s and shrinking one would take minutes; the failure
# message names the whole scenario and the first differing record.
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow],
          phases=(Phase.explicit, Phase.reuse, Phase.generate))
@given(perturbed_paper_scenarios())
def test_perturbed_paper_scenarios_bit_for_bit(case):
    """Perturbed paper scenarios (see ``perturbed_paper_scenarios``): the reference and
    tvset agree bit for bit on every recorded array and on the event log, or both report a
    divergence. Overlapping avoidance ellipses (tvset rejects them) are skipped; with these
    ranges they do not occur in practice.

    The ranges are not narrowed to make the agreement exact: it held on every scenario tried
    (hundreds from this strategy, and more from wider ranges: up to 34 followers, thin and
    arbitrarily tilted ellipses, k from 0.1 to 3, transitions of 0.02 to 5 s, dt up to 0.05).
    The reference leaves out only tvset's rescaled control for ``|σ|²`` or ``|μ|`` >= 1e150 and
    its retry of shorter transitions when a quintic's coefficients are not finite (it raises
    ``FloatingPointError`` there); neither is reached here."""
    d, t_end, dt = case
    agree_or_both_diverge(ppr.simulate_paper_policy, "paper", d, t_end, dt)


def agree_or_both_diverge(reference, policy, d, t_end, dt):
    """The body of the perturbed-scenario properties: ``reference`` (a reference's simulate)
    and ``tvset.simulate(..., policy=policy)`` on the scenario dict ``d`` agree bit for bit,
    or both report a divergence. A scenario tvset rejects for overlapping avoidance ellipses
    is skipped (``assume``); any other rejection fails (the strategies move every start out of
    the ellipses)."""
    try:
        s = tvset.Scenario.from_dict(d)
    except tvset.ScenarioError as err:
        assert "overlap" in str(err), err
        assume(False)
    try:
        theirs = tvset.simulate(s, t_end=t_end, dt=dt, policy=policy, record_every=1)
    except tvset.SimulationError:
        with pytest.raises(FloatingPointError):
            reference(s.to_dict(), t_end=t_end, dt=dt)
        return
    ours = reference(s.to_dict(), t_end=t_end, dt=dt)
    assert_identical(ours, theirs, f"t_end = {t_end!r}, dt = {dt!r}, scenario {s.to_dict()!r}")
