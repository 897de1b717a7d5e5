"""tvset.simulate and SimResult: shapes and dtypes, the paper preset's guarantees, strides,
errors, save/load, and the recorded run checked against independent numpy computations."""

from __future__ import annotations

import pickle
import re
import threading

import numpy as np
import pytest

import numpy_reference as ref
import tvset


@pytest.fixture(scope="module")
def paper() -> tvset.Scenario:
    return tvset.Scenario.paper()


@pytest.fixture(scope="module")
def guarded(paper) -> tvset.SimResult:
    return tvset.simulate(paper)


@pytest.fixture(scope="module")
def literal(paper) -> tvset.SimResult:
    return tvset.simulate(paper, policy="paper")


def nominal_targets(result: tvset.SimResult, offsets: np.ndarray):
    """p_i = [x_L + l_x, y_L + l_y, ẋ_L, ẏ_L] (eq 28), ṗ_i = [ẋ_L, ẏ_L, ẍ_L, ÿ_L], u_e = [ẍ_L, ÿ_L]."""
    lead = result.leader
    n, q = len(result.t), result.q
    target = np.concatenate([lead[:, None, :2] + offsets[None], np.broadcast_to(lead[:, None, 2:4], (n, q, 2))], axis=2)
    rate = np.broadcast_to(lead[:, None, 2:6], (n, q, 4))
    return target, rate, lead[:, 4:6]


def test_shapes_and_dtypes(guarded, paper):
    r = guarded
    n, q, m = 8001, 2, 3
    assert (r.q, r.m, r.dt, r.policy) == (q, m, 0.01, "guarded")
    expected = {
        "t": ((n,), np.float64),
        "states": ((n, q, 4), np.float64),
        "leader": ((n, 6), np.float64),
        "controls": ((n, q, 2), np.float64),
        "modes": ((n, q + 1), np.uint8),
        "mode_obstacles": ((n, q + 1), np.int32),
        "formation_error": ((n,), np.float64),
        "min_level": ((q + 1, m), np.float64),
        "peak_control": ((q,), np.float64),
        "control_energy": ((q,), np.float64),
        "switches": ((q + 1,), np.uint32),
        "blocked": ((q + 1,), np.bool_),
    }
    for name, (shape, dtype) in expected.items():
        arr = getattr(r, name)
        assert isinstance(arr, np.ndarray), name
        assert arr.shape == shape and arr.dtype == dtype, (name, arr.shape, arr.dtype)
    assert isinstance(r.final_formation_error, float)
    assert r.scenario == paper
    np.testing.assert_allclose(r.t, 0.01 * np.arange(n), rtol=0, atol=1e-9)
    assert r.t[-1] == 80.0 and r.t_end == 80.0
    assert set(np.unique(r.modes)) <= {0, 1, 2, 3}
    # mode_obstacles is -1 exactly in nominal mode, else a valid obstacle index.
    assert np.array_equal(r.mode_obstacles == -1, r.modes == 0)
    assert r.mode_obstacles.max() < m
    assert tvset.MODE_NAMES == ("nominal", "transition_in", "on_cycle", "transition_out")
    assert tvset.EVENT_KINDS == ("detected", "reached_cycle", "leaving", "rejoined", "blocked")


@pytest.mark.parametrize(
    "scenario, opts",
    [
        (tvset.Scenario.paper(), dict(t_end=3.0)),
        (tvset.Scenario.paper(), dict(t_end=3.0, record_every=0)),
        (tvset.Scenario.grid(30, 4), dict(t_end=1.0, record_every=7)),
        (tvset.Scenario.grid(3, 0), dict(t_end=0.0)),
    ],
)
def test_results_of_the_binding_are_those_the_checked_constructor_makes(scenario, opts):
    """``simulate`` and ``simulate_many`` take the binding's dict as it is
    (``SimResult._of_binding``); the public constructor, which converts and checks it, makes
    the same result of it: the same attributes with the same types, the arrays the very same
    objects (already of their dtypes: nothing converted), the events equal."""
    from tvset import _tvset

    kw = {**dict(dt=None, policy=None, record_every=None, pair_levels="auto"), **opts}
    raw = _tvset.simulate_arrays(scenario, parallel=None, **kw)
    (raw_many,) = _tvset.simulate_many_arrays([scenario], threads=1, progress=None, **kw)
    for data in (raw, raw_many):
        fast, checked = tvset.SimResult._of_binding(dict(data), scenario), tvset.SimResult(dict(data), scenario)
        assert vars(fast).keys() == vars(checked).keys()
        for name, value in vars(checked).items():
            got = getattr(fast, name)
            assert type(got) is type(value), name
            if isinstance(value, np.ndarray):
                assert got is value, f"{name} was converted"
            else:
                assert got == value, name
        assert fast == checked
    assert tvset.simulate(scenario, **opts) == tvset.SimResult(dict(raw), scenario)
    (many,) = tvset.simulate_many([scenario], **opts)
    assert type(many) is tvset.SimResult and many == tvset.simulate(scenario, **opts)


def test_initial_conditions(guarded, paper):
    np.testing.assert_array_equal(guarded.states[0], paper.initial_states)
    np.testing.assert_array_equal(guarded.leader[0], paper.leader_path(0.0))


def encounters(result: tvset.SimResult, vehicle):
    """The vehicle's events split into encounters: lists of (kind, t, obstacle)."""
    out, current = [], []
    for e in result.events:
        if e["vehicle"] != vehicle:
            continue
        if e["kind"] == "detected" and current:
            out.append(current)
            current = []
        current.append((e["kind"], e["t"], e["obstacle"]))
    if current:
        out.append(current)
    return out


def test_guarded_policy_keeps_the_guarantees(guarded):
    r = guarded
    assert r.min_level.min() >= -1e-6
    assert r.final_formation_error < 1e-6
    assert not r.blocked.any()
    # No chattering: each encounter is entered once and left once (four switches), and all
    # vehicles end nominal.
    for column, v in enumerate(["leader", 0, 1]):
        assert r.switches[column] == 4 * len(encounters(r, v)), v
    assert (r.modes[-1] == 0).all()
    # The formation error decays after the last obstacle.
    last_event = max(e["t"] for e in r.events)
    after = r.formation_error[r.t > last_event]
    assert after[-1] < 1e-6 and after[-1] <= after[0]
    assert r.formation_error[0] > 10.0  # it started far from the formation


def test_events_structure(guarded):
    events = guarded.events
    assert isinstance(events, list) and events
    for e in events:
        assert set(e) == {"t", "vehicle", "kind", "obstacle"}
        assert isinstance(e["t"], float)
        assert e["vehicle"] == "leader" or (isinstance(e["vehicle"], int) and 0 <= e["vehicle"] < guarded.q)
        assert e["kind"] in tvset.EVENT_KINDS
        assert isinstance(e["obstacle"], int) and 0 <= e["obstacle"] < guarded.m
    times = [e["t"] for e in events]
    assert times == sorted(times)
    # Each encounter is detected, reached_cycle, leaving, rejoined, about one obstacle; the
    # leader meets the third obstacle, each follower first meets "its" obstacle (SPEC §7).
    for v, first in (("leader", 2), (0, 0), (1, 1)):
        mine = encounters(guarded, v)
        assert mine and mine[0][0][2] == first, v
        for enc in mine:
            assert [k for k, _, _ in enc] == ["detected", "reached_cycle", "leaving", "rejoined"], v
            assert len({o for _, _, o in enc}) == 1


def test_events_agree_with_the_recorded_modes(guarded):
    # Between "detected" and "rejoined" a vehicle is not nominal (and on the cycle between
    # "reached_cycle" and "leaving"); outside every encounter it is nominal.
    r = guarded
    eps = 1e-9
    for column, v in enumerate(["leader", 0, 1]):
        outside = np.ones(len(r.t), dtype=bool)
        for enc in encounters(r, v):
            t = {k: tk for k, tk, _ in enc}
            obstacle = enc[0][2]
            inside = (r.t > t["detected"] + eps) & (r.t < t["rejoined"] - eps)
            assert (r.modes[inside, column] != 0).all()
            assert (r.mode_obstacles[inside, column] == obstacle).all()
            on_cycle = (r.t > t["reached_cycle"] + eps) & (r.t < t["leaving"] - eps)
            assert (r.modes[on_cycle, column] == 2).all()
            outside &= (r.t < t["detected"] - eps) | (r.t > t["rejoined"] + eps)
        assert (r.modes[outside, column] == 0).all()


def test_paper_policy_enters_the_ellipses(literal):
    r = literal
    assert r.policy == "paper"
    assert r.min_level.min() < -0.05  # the literal rules cut through (SPEC §6)
    assert r.switches.max() > 4  # and chatter
    assert r.min_level.shape == (3, 3)


def test_leader_follows_the_sinusoid_in_nominal_mode(guarded):
    # Independent numpy: x = t, y = 2 sin(0.3 t) and its derivatives wherever the leader is nominal.
    r = guarded
    nominal = r.modes[:, 0] == 0
    assert nominal.sum() > 6000
    t = r.t[nominal]
    want = np.column_stack(
        [t, 2 * np.sin(0.3 * t), np.ones_like(t), 0.6 * np.cos(0.3 * t), 0 * t, -0.18 * np.sin(0.3 * t)]
    )
    np.testing.assert_allclose(r.leader[nominal], want, rtol=0, atol=1e-12)
    # While avoiding, the leader really deviates from its nominal path.
    assert np.abs(r.leader[~nominal, 1] - 2 * np.sin(0.3 * r.t[~nominal])).max() > 1.0


def test_formation_error_recomputed_in_numpy(guarded, paper):
    target, _, _ = nominal_targets(guarded, paper.offsets)
    err = np.linalg.norm(guarded.states - target, axis=2).max(axis=1)
    np.testing.assert_allclose(guarded.formation_error, err, rtol=1e-12, atol=1e-12)
    assert guarded.final_formation_error == pytest.approx(err[-1], rel=1e-9, abs=1e-15)


def test_nominal_controls_are_eq_11_in_numpy(guarded, paper):
    # Where a follower is nominal, its control is eq 11 (numpy reference) for the targets of eq 28.
    target, rate, ue = nominal_targets(guarded, paper.offsets)
    gamma, c0 = paper.controller["gamma"], paper.controller["c0"]
    for i in range(guarded.q):
        nominal = guarded.modes[:, i + 1] == 0
        u, *_ = ref.control_terms(gamma, c0, guarded.states[nominal, i], target[nominal, i], rate[nominal, i], ue[nominal])
        scale = 1.0 + np.abs(u).max()
        np.testing.assert_allclose(guarded.controls[nominal, i], u, rtol=0, atol=1e-9 * scale)


def test_states_integrate_the_double_integrator(guarded):
    # ẋ = v: the trapezoid rule on the recorded velocities reproduces the positions (O(dt²)).
    r = guarded
    pos, vel = r.states[:, :, :2], r.states[:, :, 2:]
    dpos = np.diff(pos, axis=0) / r.dt
    trap = 0.5 * (vel[1:] + vel[:-1])
    # The trapezoid error is (dt²/12)·|v̈| = (dt²/12)·|u̇|.
    du = np.abs(np.diff(r.controls, axis=0)).max() / r.dt
    assert np.abs(dpos - trap).max() <= 2.0 * r.dt**2 / 12.0 * du


@pytest.mark.parametrize("safety_level", [0.1, 1.0, 3.0])
def test_min_level_against_recorded_positions(safety_level):
    # min_level is min(k, minimum over every integration step and the interpolant between
    # steps): for every pair, at most min(k, minimum over the recorded positions) and close to
    # it with record_every = 1, and exactly k for the pairs that never came below k.
    d = tvset.Scenario.paper().to_dict()
    d["avoidance"]["safety_level"] = safety_level
    s = tvset.Scenario.from_dict(d)
    r = tvset.simulate(s, t_end=60.0)
    k = s.safety_level
    assert k == safety_level and r.min_level.max() <= k
    paths = [r.leader[:, :2]] + [r.states[:, i, :2] for i in range(r.q)]
    below = 0
    for v, xy in enumerate(paths):
        for j, e in enumerate(s.ellipses):
            recorded = min(ref.level(e.center, e.a, e.b, e.phi, xy).min(), k)
            assert r.min_level[v, j] <= recorded + 1e-9, (v, j)
            assert recorded - r.min_level[v, j] < 1e-3, (v, j)
            below += recorded < k
    assert 0 < below < r.min_level.size  # both kinds of pair occur


@pytest.mark.parametrize("stride", [1, 3, 7, 1000, 5000])
def test_record_every_strides(paper, stride):
    r = tvset.simulate(paper, t_end=10.0, record_every=stride)
    steps = 1000
    n = steps // stride + 1 + (steps % stride != 0)
    assert r.t.shape == (n,) and r.states.shape == (n, 2, 4) and r.modes.shape == (n, 3)
    assert r.t[-1] == pytest.approx(10.0)
    np.testing.assert_allclose(r.t[:-1], 0.01 * stride * np.arange(n - 1), atol=1e-9)
    full = tvset.simulate(paper, t_end=10.0)
    idx = np.round(r.t / 0.01).astype(int)
    np.testing.assert_array_equal(r.states, full.states[idx])
    np.testing.assert_array_equal(r.leader, full.leader[idx])
    np.testing.assert_array_equal(r.modes, full.modes[idx])
    # The metrics are over every step, whatever is recorded.
    np.testing.assert_array_equal(r.min_level, full.min_level)
    assert r.events == full.events
    assert r.final_formation_error == full.final_formation_error


def test_record_every_zero_records_nothing_but_computes_metrics(paper, guarded):
    r = tvset.simulate(paper, record_every=0)
    assert r.t.shape == (0,) and r.states.shape == (0, 2, 4) and r.leader.shape == (0, 6)
    assert r.controls.shape == (0, 2, 2) and r.modes.shape == (0, 3) and r.formation_error.shape == (0,)
    np.testing.assert_array_equal(r.min_level, guarded.min_level)
    assert r.events == guarded.events
    assert r.final_formation_error == guarded.final_formation_error
    assert "nothing recorded" in r.summary()


def test_arguments_default_to_the_scenario(paper):
    d = paper.to_dict()
    d["simulation"] = {"t_end": 3.0, "dt": 0.02, "record_every": 5}
    d["avoidance"]["policy"] = "paper"
    s = tvset.Scenario.from_dict(d)
    r = tvset.simulate(s)
    assert (r.policy, r.dt, r.t[-1], len(r.t)) == ("paper", 0.02, 3.0, 31)
    r = tvset.simulate(s, t_end=1.0, dt=0.01, policy="guarded", record_every=1)
    assert (r.policy, r.dt, r.t[-1], len(r.t)) == ("guarded", 0.01, 1.0, 101)


def test_t_end_zero(paper):
    r = tvset.simulate(paper, t_end=0.0)
    assert r.t.tolist() == [0.0] and r.events == []


def test_parallel_is_bit_identical(paper):
    a = tvset.simulate(paper, t_end=30.0, parallel=False)
    b = tvset.simulate(paper, t_end=30.0, parallel=True)
    assert a == b


@pytest.mark.parametrize(
    "kwargs, cls, fragment",
    [
        (dict(policy="bogus"), tvset.InvalidParameterError, "policy"),
        (dict(dt=0.0), tvset.InvalidParameterError, "dt"),
        (dict(dt=-0.01), tvset.InvalidParameterError, "dt"),
        (dict(dt=float("nan")), tvset.InvalidParameterError, "dt"),
        (dict(t_end=-1.0), tvset.InvalidParameterError, "t_end"),
        (dict(t_end=float("inf")), tvset.InvalidParameterError, "t_end"),
        (dict(record_every=-1), tvset.InvalidParameterError, "record_every"),
    ],
)
def test_bad_arguments(paper, kwargs, cls, fragment):
    with pytest.raises(cls) as info:
        tvset.simulate(paper, **kwargs)
    assert isinstance(info.value, ValueError)
    assert fragment in str(info.value)


def test_wrong_scenario_type():
    with pytest.raises(TypeError, match="tvset.Scenario"):
        tvset.simulate("paper")  # type: ignore[arg-type]


def test_divergence_is_a_simulation_error(paper):
    # 9e99 is within the simulator's range; a gain of 1e4 takes the velocity past it at once.
    d = paper.to_dict()
    d["followers"][0]["initial_state"] = [-20.0, -2.0, 9e99, 0.0]
    d["controller"] = {"gamma": 1.0, "c0": 1e4}
    s = tvset.Scenario.from_dict(d)
    with pytest.raises(tvset.SimulationError, match="diverged at t = 0.01: follower 0 has state") as info:
        tvset.simulate(s, t_end=1.0)
    assert isinstance(info.value, RuntimeError)


@pytest.mark.parametrize(
    "field, value, path, says",
    [
        (("followers", 0, "initial_state"), [-20.0, -2.0, 1e200, 0.0], "followers[0].initial_state[2]", "1e200"),
        (("followers", 0, "offset"), [1e101, 0.0], "followers[0].offset[0]", "1e101"),
        (("leader", "path", "amplitude"), 1e101, "leader.path", "velocity[1] at t = 0 is 3e100"),
        (("leader", "path", "speed"), 1e101, "leader.path", "velocity[0] at t = 0 is 1e101"),
    ],
)
def test_a_start_beyond_the_simulators_range_is_a_scenario_error(paper, field, value, path, says):
    # A scenario, not a run: refused at construction (a ValueError naming the field), never a
    # SimulationError (a RuntimeError) from a constructor.
    d = paper.to_dict()
    at = d
    for key in field[:-1]:
        at = at[key]
    at[field[-1]] = value
    with pytest.raises(tvset.ScenarioError, match=re.escape(f"scenario error at `{path}`")) as info:
        tvset.Scenario.from_dict(d)
    assert isinstance(info.value, ValueError) and says in str(info.value) and "1e100" in str(info.value)


def test_summary(guarded, literal):
    text = guarded.summary()
    assert text.startswith("scenario 'paper': 2 followers, 3 obstacles, policy guarded")
    assert f"events ({len(guarded.events)}):" in text and "reached_cycle" in text
    assert "minimum level" in text and "obstacle 2" in text
    assert "no vehicle entered an avoidance ellipse" in text
    assert "final formation error" in text
    long = literal.summary()
    assert "AN ELLIPSE WAS ENTERED" in long
    # A long event log is shortened.
    assert len(long.splitlines()) < 80 and "more events" in long
    assert repr(guarded).startswith("SimResult(n=8001, q=2, m=3, policy='guarded'")


def test_summary_verdict_tells_a_graze_within_the_tolerance_from_a_clean_run(paper):
    # At dt = 0.1 the leader grazes an ellipse by less than the guarantee's 1e-6: the verdict
    # says so rather than "no vehicle entered" (nor "entered").
    r = tvset.simulate(paper, dt=0.1, record_every=0)
    worst = float(r.min_level.min())
    assert -1e-6 <= worst < 0.0, worst
    line = [x for x in r.summary().splitlines() if "overall minimum" in x][0]
    assert line.endswith("an ellipse grazed, within the safety guarantee's tolerance (l >= -1e-6)"), line


@pytest.mark.parametrize("max_events", [0, 1, 2, 5, 11, 40, 356, 357, 1000])
def test_summary_lists_at_most_max_events(literal, max_events):
    n = len(literal.events)
    assert n == 357
    lines = literal.summary(max_events=max_events).splitlines()
    start = lines.index(f"events ({n}):")
    block = lines[start + 1 : lines.index("", start)]
    rows = [x for x in block[1:] if "more events" not in x]
    skipped = [x for x in block if "more events" in x]
    assert len(rows) == min(n, max_events), block[:3]
    if max_events < n:
        tail = min(10, max_events // 2)
        assert skipped == [f"  {'...':>9}  ({n - max_events} more events)"]
        # The first rows are the log's first events, the last its last.
        first = [f"{e['t']:9.2f}" for e in literal.events[: max_events - tail]]
        assert [x[2:11] for x in rows[: max_events - tail]] == first
        if tail:
            assert [x[2:11] for x in rows[-tail:]] == [f"{e['t']:9.2f}" for e in literal.events[-tail:]]
    else:
        assert skipped == []


def test_mode_names(guarded):
    names = guarded.mode_names("leader")
    assert len(names) == len(guarded.t) and set(names) <= set(tvset.MODE_NAMES)
    assert guarded.mode_names(1)[0] == "nominal"
    assert guarded.mode_names(0) == [tvset.MODE_NAMES[c] for c in guarded.modes[:, 1]]
    # Follower indices are 0..q-1; a negative one is an error (-1 once named the leader).
    for bad in (5, 2, -1, -2):
        with pytest.raises(IndexError, match=f"got {bad}"):
            guarded.mode_names(bad)


def test_save_load_round_trip_is_exact(guarded, literal, tmp_path):
    for r in (guarded, literal):
        path = r.save(tmp_path / f"{r.policy}.npz")
        assert path.exists() and path.stat().st_size > 0
        back = tvset.load(path)
        assert back == r
        for name in ("t", "states", "leader", "controls", "modes", "mode_obstacles", "min_level", "blocked"):
            a, b = getattr(r, name), getattr(back, name)
            assert a.dtype == b.dtype and np.array_equal(a, b), name
        assert back.events == r.events and back.scenario == r.scenario
        assert back.final_formation_error == r.final_formation_error
    # The suffix is added as numpy does, and str paths work.
    path = guarded.save(str(tmp_path / "run"))
    assert path.name == "run.npz" and tvset.load(str(path)) == guarded


def test_save_load_record_every_zero(paper, tmp_path):
    r = tvset.simulate(paper, t_end=5.0, record_every=0)
    assert tvset.load(r.save(tmp_path / "empty.npz")) == r


def test_saved_file_needs_no_pickle(guarded, tmp_path):
    path = guarded.save(tmp_path / "r.npz")
    with np.load(path, allow_pickle=False) as npz:
        assert "meta" in npz.files and npz["meta"].shape == ()
        np.testing.assert_array_equal(npz["states"], guarded.states)


def test_load_finds_the_file_save_named(guarded, tmp_path):
    # save("run") writes run.npz (as numpy does); load("run") reads it.
    assert guarded.save(tmp_path / "run").name == "run.npz"
    assert tvset.load(tmp_path / "run") == guarded and tvset.load(str(tmp_path / "run")) == guarded
    # A file of that very name is read as it is (and refused when it is no archive).
    (tmp_path / "run").write_text("{}")
    with pytest.raises(tvset.TvsetIOError, match="not an .npz archive"):
        tvset.load(tmp_path / "run")


def test_load_of_another_kind_of_file_does_not_suggest_unpickling(tmp_path):
    for name, data in [("r.json", b'{"a": 1}'), ("r.npz", b"not a zip file"), ("empty.npz", b"")]:
        (tmp_path / name).write_bytes(data)
        with pytest.raises(tvset.TvsetIOError, match="not a saved tvset result") as info:
            tvset.load(tmp_path / name)
        assert name in str(info.value) and "not an .npz archive" in str(info.value)
        assert "pickle" not in str(info.value)


def test_load_errors(tmp_path):
    with pytest.raises(tvset.TvsetIOError):
        tvset.load(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    with pytest.raises(tvset.TvsetIOError):
        tvset.load(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(tvset.TvsetIOError, match="not a saved tvset result"):
        tvset.load(tmp_path / "other.npz")
    with pytest.raises(tvset.TvsetIOError):
        tvset.simulate(tvset.Scenario.paper(), t_end=0.1).save(tmp_path / "no" / "such" / "dir.npz")


def test_results_pickle(guarded):
    assert pickle.loads(pickle.dumps(guarded)) == guarded


def test_simulate_runs_in_threads(paper, guarded):
    # The run releases the GIL; several threads get the same, correct results.
    results = [None] * 3

    def work(k):
        results[k] = tvset.simulate(paper)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(3)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert all(r == guarded for r in results)


def test_docstring_examples_of_the_python_layer():
    # doctest.testmod(tvset) skips methods defined outside the `tvset` module itself; run
    # these explicitly (module=False: no module filter).
    import doctest

    from tvset import plot

    finder = doctest.DocTestFinder()
    runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    attempted = 0
    targets = [
        (tvset.SimResult, "SimResult", False),
        (tvset.simulate, "simulate", False),
        (tvset.load, "load", False),
        (tvset.Scenario, "Scenario", False),  # its static methods are skipped by testmod(tvset)
        (plot, "plot", None),  # the module's own functions only
    ]
    for obj, name, module in targets:
        for test in finder.find(obj, name, module=module, globs={}):
            result = runner.run(test)
            assert result.failed == 0, test.name
            attempted += result.attempted
    assert attempted >= 45


def test_python_layer_has_numpydoc_docstrings():
    for obj in (tvset.simulate, tvset.load, tvset.SimResult.save, tvset.SimResult.summary):
        assert "Returns" in obj.__doc__ and "Examples" in obj.__doc__, obj
    for name in ("from_json", "from_toml", "load", "from_dict", "leader_path"):
        doc = getattr(tvset.Scenario, name).__doc__
        assert "Parameters" in doc and "Returns" in doc and "Examples" in doc, name
    assert tvset.Scenario.__doc__ and "Examples" in tvset.Scenario.__doc__
    for name in ("simulate", "load", "SimResult", "Scenario"):
        assert getattr(tvset, name).__module__ == "tvset"
