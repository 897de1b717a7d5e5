"""tvset.Scenario: the paper preset, JSON/TOML round trips, files, errors naming the field."""

from __future__ import annotations

import copy
import json
import pickle
import re

import numpy as np
import pytest

import numpy_reference as ref
import tvset


def paper_dict() -> dict:
    return tvset.Scenario.paper().to_dict()


def test_paper_preset_is_the_papers_scenario():
    s = tvset.Scenario.paper()
    assert s.name == "paper"
    assert (s.n_followers, s.n_obstacles) == (2, 3)
    np.testing.assert_array_equal(s.offsets, [[-5.0, 7.0], [-12.0, 0.0]])
    np.testing.assert_array_equal(s.initial_states, [[-20.0, -2.0, -1.0, -2.0], [-1.0, -10.0, 3.0, -2.0]])
    assert s.controller == {"gamma": 0.2, "c0": 0.2}
    assert s.policy == "guarded"
    assert s.safety_level == 1.0
    assert s.simulation == {"t_end": 80.0, "dt": 0.01, "record_every": 1}
    want = [(-15, 0, 2, 4, -0.8, -0.75), (-4, -6, 2, 4, 1.2, -0.32), (26, 1.5, 2, 4, -0.8, -0.22)]
    got = [(*o["center"], o["a"], o["b"], o["phi"], o["omega"]) for o in s.obstacles]
    assert got == [tuple(float(x) for x in w) for w in want]
    for e, c, o in zip(s.ellipses, s.limit_cycles, s.obstacles):
        assert isinstance(e, tvset.Ellipse) and isinstance(c, tvset.LimitCycle)
        assert e == tvset.Ellipse(o["center"], o["a"], o["b"], o["phi"])
        assert c.ellipse == e and c.omega == o["omega"]


def test_leader_path_is_the_papers_sinusoid():
    s = tvset.Scenario.paper()
    t = np.linspace(0.0, 80.0, 321)
    k = s.leader_path(t)
    assert k.shape == (321, 6) and k.dtype == np.float64
    want = np.column_stack(
        [t, 2 * np.sin(0.3 * t), np.ones_like(t), 0.6 * np.cos(0.3 * t), 0 * t, -0.18 * np.sin(0.3 * t)]
    )
    np.testing.assert_allclose(k, want, rtol=0, atol=1e-12)
    assert s.leader_path(2.0).shape == (6,)


def test_json_toml_dict_and_pickle_round_trips():
    s = tvset.Scenario.paper()
    assert tvset.Scenario.from_json(s.to_json()) == s
    assert tvset.Scenario.from_toml(s.to_toml()) == s
    assert tvset.Scenario.from_dict(s.to_dict()) == s
    assert pickle.loads(pickle.dumps(s)) == s
    assert json.loads(s.to_json()) == s.to_dict()
    other = paper_dict()
    other["followers"][0]["offset"] = [-5.0, 6.0]
    assert tvset.Scenario.from_dict(other) != s
    assert repr(s) == "Scenario(name='paper', followers=2, obstacles=3, policy='guarded')"


def test_load_json_and_toml_files(tmp_path):
    s = tvset.Scenario.paper()
    (tmp_path / "a.json").write_text(s.to_json())
    (tmp_path / "b.toml").write_text(s.to_toml())
    (tmp_path / "c.TOML").write_text(s.to_toml())
    for name in ("a.json", "b.toml", "c.TOML"):
        assert tvset.Scenario.load(tmp_path / name) == s  # os.PathLike
        assert tvset.Scenario.load(str(tmp_path / name)) == s


def test_minimal_scenario_takes_the_defaults():
    s = tvset.Scenario.from_json(
        '{"leader": {"path": {"kind": "line", "start": [0, 0], "velocity": [1, 0]}},'
        ' "followers": [{"offset": [-2, 0], "initial_state": [0, 1, 0, 0]}]}'
    )
    assert s.name is None and repr(s).startswith("Scenario(name=None,")
    assert (s.n_followers, s.n_obstacles, s.policy) == (1, 0, "guarded")
    assert s.simulation == {"t_end": 80.0, "dt": 0.01, "record_every": 1}
    np.testing.assert_array_equal(s.leader_path([0.0, 2.0])[:, :2], [[0, 0], [2, 0]])


def test_missing_file_is_an_io_error(tmp_path):
    with pytest.raises(tvset.TvsetIOError) as info:
        tvset.Scenario.load(tmp_path / "missing.json")
    assert isinstance(info.value, OSError)
    assert "missing.json" in str(info.value)


def mutate(path, value):
    d = paper_dict()
    node = d
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return d


@pytest.mark.parametrize(
    "change, fragments",
    [
        (lambda d: d["controller"].update(c1=3.0), ["controller", "c1"]),  # unknown field
        (lambda d: d.update(extra=1), ["extra"]),
        (lambda d: d["obstacles"][0].update(a="two"), ["obstacles[0].a"]),  # wrong type
        (lambda d: d["followers"][1].update(initial_state=[0, 1, 2]), ["followers[1].initial_state"]),
        (lambda d: d["obstacles"][1].update(b=-4.0), ["obstacles[1].b", "-4"]),  # bad value
        (lambda d: d["controller"].update(gamma=2.0), ["controller.gamma", "2"]),
        (lambda d: d["avoidance"].update(safety_level=0.0), ["avoidance.safety_level"]),
        (lambda d: d["avoidance"].update(policy="nope"), ["avoidance.policy"]),
        (lambda d: d["simulation"].update(dt=0.0), ["simulation.dt"]),
        (lambda d: d["simulation"].update(t_end=-1.0), ["simulation.t_end"]),
        (lambda d: d["leader"]["path"].update(kind="spiral"), ["leader.path", "spiral"]),
        (lambda d: d.update(followers=[]), ["followers"]),
        (lambda d: d.pop("leader"), ["leader"]),
    ],
)
def test_errors_name_the_field(change, fragments):
    d = paper_dict()
    change(d)
    with pytest.raises(tvset.ScenarioError) as info:
        tvset.Scenario.from_dict(d)
    msg = str(info.value)
    assert isinstance(info.value, ValueError)
    for f in fragments:
        assert f in msg, (f, msg)
    # No line and column: the JSON text from_dict parses is its own, never seen by the user.
    assert "line " not in msg and "column" not in msg, msg
    # The same error through JSON text, there with the position in that text.
    with pytest.raises(tvset.ScenarioError) as again:
        tvset.Scenario.from_json(json.dumps(d))
    assert re.sub(r" at line \d+ column \d+", "", str(again.value)) == msg


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf"), np.float64("nan")])
@pytest.mark.parametrize(
    "path, where",
    [
        (("followers", 0, "initial_state", 3), "followers[0].initial_state[3]"),
        (("obstacles", 2, "a"), "obstacles[2].a"),
        (("controller", "gamma"), "controller.gamma"),
    ],
)
def test_non_finite_numbers_in_a_dict_are_named_by_path_and_value(value, path, where):
    # JSON cannot hold them: from_dict names them itself, with the message TOML's validation
    # gives (once: "expected value at line 1 column 208").
    d = mutate(path, value)
    with pytest.raises(tvset.ScenarioError) as info:
        tvset.Scenario.from_dict(d)
    assert str(info.value) == f"scenario error at `{where}`: non-finite value {_rust_float(value)}"
    # A numpy array holding one is named the same way.
    if path[0] == "followers":
        d["followers"][0]["initial_state"] = np.array(d["followers"][0]["initial_state"])
        with pytest.raises(tvset.ScenarioError, match=re.escape(f"`{where}`: non-finite value")):
            tvset.Scenario.from_dict(d)


@pytest.mark.parametrize("value", [10**400, -(10**309), 2**1024, 7**50000], ids=["1e400", "-1e309", "2**1024", "7**50000"])
@pytest.mark.parametrize(
    "path, where",
    [
        (("obstacles", 0, "a"), "obstacles[0].a"),
        (("followers", 1, "offset", 0), "followers[1].offset[0]"),
        (("simulation", "record_every"), "simulation.record_every"),
    ],
)
def test_an_integer_beyond_float64_in_a_dict_is_named_by_path(value, path, where):
    # (It was reported at `<root>` with the line and column of the JSON text written
    # internally; an integer of more than 4300 digits, which Python will not print, gave a raw
    # ValueError.) An integer within the range is a number as before.
    with pytest.raises(tvset.ScenarioError) as info:
        tvset.Scenario.from_dict(mutate(path, value))
    assert str(info.value) == (
        f"scenario error at `{where}`: number out of range: an integer of {value.bit_length()} bits, "
        "beyond float64 (about 1.8e308, 1024 bits)"
    )
    assert tvset.Scenario.from_dict(mutate(("obstacles", 0, "a"), 3)).obstacles[0]["a"] == 3.0


def _rust_float(v: float) -> str:
    return "NaN" if v != v else ("inf" if v > 0 else "-inf")


def test_toml_errors_name_the_field():
    text = tvset.Scenario.paper().to_toml().replace("omega = -0.75", 'omega = "fast"')
    with pytest.raises(tvset.ScenarioError, match=r"obstacles\[0\]\.omega"):
        tvset.Scenario.from_toml(text)
    with pytest.raises(tvset.ScenarioError):
        tvset.Scenario.from_toml("this is = = not toml")


def test_json_syntax_error_gives_line_and_column():
    with pytest.raises(tvset.ScenarioError, match="line 1 column"):
        tvset.Scenario.from_json('{"leader": ')


def test_overlapping_obstacles_are_rejected():
    d = paper_dict()
    d["obstacles"][1] = dict(d["obstacles"][0], center=[-14.0, 1.0], omega=0.5)
    with pytest.raises(tvset.ScenarioError, match="obstacles 0 and 1 overlap"):
        tvset.Scenario.from_dict(d)


def test_disjoint_ellipses_close_together_are_accepted():
    # Bounding discs (radius 4) disjoint, safety discs (radius 4 * sqrt(2)) not: accepted.
    d = paper_dict()
    d["obstacles"][1] = dict(d["obstacles"][0], center=[-15.0, 9.0])
    s = tvset.Scenario.from_dict(d)
    e0, e1 = s.ellipses[:2]
    # Independent check with numpy: no point of one ellipse lies inside the other.
    s_ = np.linspace(0, 2 * np.pi, 721)
    o = s.obstacles[1]
    c, phi = np.asarray(o["center"]), o["phi"]
    pts = c + np.column_stack([o["a"] * np.cos(s_), o["b"] * np.sin(s_)]) @ ref.rotation(phi)
    assert ref.level(e0.center, e0.a, e0.b, e0.phi, pts).min() > 0
    assert e1.level(pts).max() < 1e-12


@pytest.mark.parametrize(
    "vehicle, state, fragment",
    [
        (0, [-15.0, 0.0, 0.0, 0.0], "follower 0 starts inside the avoidance ellipse of obstacle 0"),
        (1, [-4.0, -6.5, 0.0, 0.0], "follower 1 starts inside the avoidance ellipse of obstacle 1"),
    ],
)
def test_start_inside_an_obstacle_is_rejected(vehicle, state, fragment):
    d = paper_dict()
    d["followers"][vehicle]["initial_state"] = state
    with pytest.raises(tvset.ScenarioError, match=fragment):
        tvset.Scenario.from_dict(d)


def test_leader_starting_inside_is_rejected():
    d = paper_dict()
    d["obstacles"][2] = dict(d["obstacles"][2], center=[0.5, 0.0], a=1.0, b=1.0)
    with pytest.raises(tvset.ScenarioError, match="leader starts inside"):
        tvset.Scenario.from_dict(d)


def test_scenario_cannot_be_constructed_directly():
    with pytest.raises(TypeError):
        tvset.Scenario()  # type: ignore[call-arg]


def test_a_scenarios_arrays_are_read_only_and_its_dicts_copies():
    # Writing into what a property returns would change nothing: the arrays refuse it, the
    # dicts and lists are new each time (a changed scenario goes through to_dict/from_dict).
    s = tvset.Scenario.paper()
    for name in ("offsets", "initial_states"):
        a = getattr(s, name)
        assert not a.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            a[0, 0] = 3.0
        b = a.copy()
        b[0, 0] = 3.0  # a copy is the user's to change
        assert getattr(s, name)[0, 0] == tvset.Scenario.paper().to_dict()["followers"][0][
            "offset" if name == "offsets" else "initial_state"
        ][0]
    s.controller["gamma"] = 0.9
    s.obstacles[0]["a"] = 3.0
    assert s.controller["gamma"] == 0.2 and s.obstacles[0]["a"] != 3.0 and s == tvset.Scenario.paper()


def test_scenarios_are_independent_values():
    d = paper_dict()
    s = tvset.Scenario.from_dict(copy.deepcopy(d))
    d["followers"][0]["offset"] = [0.0, 0.0]
    s.to_dict()["name"] = "changed"
    assert s == tvset.Scenario.paper()
    with pytest.raises(AttributeError):
        s.name = "x"  # type: ignore[misc]
