"""Large runs keep the minimum level per vehicle only (memory O(q)): past (q + 1)·m = 2²⁰ the
``min_level`` array has one column, the row minima of the per-obstacle table, and it saves,
loads and summarises like the full table."""

from __future__ import annotations

import numpy as np
import pytest

import tvset

Q, M = 1100, 1000  # (q + 1)·m = 1,101,000 > 2**20


def grid(q: int, m: int) -> tvset.Scenario:
    """q followers in rows behind a line leader, m small obstacles far off to the side."""
    side = int(np.ceil(np.sqrt(q)))
    followers = []
    for i in range(q):
        o = [-(5.0 + 4.0 * (i % side)), 4.0 * (i // side)]
        followers.append({"offset": o, "initial_state": [o[0], o[1], 1.0, 0.0]})
    obstacles = [
        {"center": [-200.0 + 4.0 * (j % 100), -50.0 - 4.0 * (j // 100)], "a": 0.5, "b": 0.8, "phi": 0.0, "omega": 0.5}
        for j in range(m)
    ]
    return tvset.Scenario.from_dict(
        {"leader": {"path": {"kind": "line", "start": [0.0, 0.0], "velocity": [1.0, 0.0]}},
         "followers": followers, "obstacles": obstacles}
    )


def test_one_column_past_the_bound_and_it_is_the_row_minimum(tmp_path):
    s = grid(Q, M)
    # The levels at t = 0 from the start positions, in numpy.
    d = s.to_dict()
    starts = np.array([[0.0, 0.0]] + [f["initial_state"][:2] for f in d["followers"]])
    levels = np.empty((Q + 1, M))
    for j, o in enumerate(d["obstacles"]):
        e = tvset.Ellipse(o["center"], o["a"], o["b"], o["phi"])
        levels[:, j] = e.level(starts)
    # A run of no step keeps min(k, start level over the nearest obstacle) per row; with the
    # safety level k at the median of those, both kinds of row occur.
    nearest = levels.min(axis=1)
    d["avoidance"]["safety_level"] = k = float(np.median(nearest))
    s = tvset.Scenario.from_dict(d)
    r = tvset.simulate(s, t_end=0.0, record_every=0)
    assert r.min_level.shape == (Q + 1, 1)
    expected = np.minimum(nearest, k)
    assert (expected < k).sum() > 100 and (expected == k).sum() > 100
    np.testing.assert_allclose(r.min_level[:, 0], expected, rtol=1e-12)
    # Save and load keep it exactly; the summary names the single column.
    path = tmp_path / "big.npz"
    r.save(path)
    back = tvset.load(path)
    assert back.min_level.shape == (Q + 1, 1)
    assert np.array_equal(back.min_level, r.min_level)
    assert "all obstacles" in r.summary()


def test_small_runs_keep_one_column_per_obstacle():
    r = tvset.simulate(grid(30, 20), t_end=0.05, record_every=0)
    assert r.min_level.shape == (31, 20)


def test_the_pair_levels_option_chooses_the_table_and_per_vehicle_is_its_row_minimum():
    # Obstacles in the formation's rows: levels vary from column to column.
    s = tvset.Scenario.grid(60, 12)
    full = tvset.simulate(s, t_end=2.0, record_every=0, pair_levels="all")
    auto = tvset.simulate(s, t_end=2.0, record_every=0)
    per = tvset.simulate(s, t_end=2.0, record_every=0, pair_levels="per_vehicle")
    assert full.min_level.shape == auto.min_level.shape == (61, 12)
    assert np.array_equal(full.min_level, auto.min_level)
    assert per.min_level.shape == (61, 1)
    # Bit for bit the row minima, and the run is otherwise the same.
    assert np.array_equal(per.min_level[:, 0], full.min_level.min(axis=1))
    assert np.array_equal(per.states, full.states) and per.events == full.events
    # Past the bound "all" still keeps every column.
    big = tvset.simulate(grid(Q, M), t_end=0.02, record_every=0, pair_levels="all")
    assert big.min_level.shape == (Q + 1, M)
    # simulate_many passes it to every run.
    many = tvset.simulate_many([s, s], t_end=2.0, record_every=0, pair_levels="per_vehicle", threads=2)
    assert all(np.array_equal(r.min_level, per.min_level) for r in many)


def test_a_bad_pair_levels_is_named():
    s = tvset.Scenario.grid(3)
    with pytest.raises(tvset.InvalidParameterError, match=r"pair_levels.*'both'|pair_levels.*\"both\""):
        tvset.simulate(s, t_end=0.1, pair_levels="both")
    with pytest.raises(TypeError, match="pair_levels must be a str"):
        tvset.simulate(s, t_end=0.1, pair_levels=1)
    with pytest.raises(tvset.InvalidParameterError, match="pair_levels"):
        tvset.simulate_many([s], t_end=0.1, pair_levels="")


def test_grid_matches_its_description_and_names_bad_sizes():
    s = tvset.Scenario.grid(10, 3)
    d = s.to_dict()
    assert (s.n_followers, s.n_obstacles) == (10, 3)
    side = 4  # ceil(sqrt(10))
    for i, f in enumerate(d["followers"]):
        r, c = divmod(i, side)
        assert f["offset"] == [-(5.0 + 4.0 * c), 4.0 * (r - (side - 1) / 2)]
        x, y, vx, vy = f["initial_state"]
        assert abs(x - f["offset"][0]) <= 0.15 and abs(y - f["offset"][1]) <= 0.15
        assert abs(vx - 1.0) <= 0.1 and abs(vy) <= 0.1
    assert tvset.Scenario.grid(10, 3) == s  # deterministic
    assert tvset.Scenario.grid(5).n_obstacles == 0
    for q, m, name in [(0, 0, "q"), (-3, 0, "q"), (10_000_001, 0, "q"), (4, 5, "m"), (4, -1, "m")]:
        with pytest.raises(tvset.InvalidParameterError, match=rf"`{name}`"):
            tvset.Scenario.grid(q, m)
    for bad in [2.5, "3", True]:
        with pytest.raises(TypeError, match="q must be"):
            tvset.Scenario.grid(bad)
