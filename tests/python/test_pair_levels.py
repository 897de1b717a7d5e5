"""Large runs keep the minimum level per vehicle only (memory O(q)): past (q + 1)·m = 2²⁰ the
``min_level`` array has one column, the row minima of the per-obstacle table, and it saves,
loads and summarises like the full table."""

from __future__ import annotations

import numpy as np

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
    r = tvset.simulate(s, t_end=0.05, record_every=0)
    assert r.min_level.shape == (Q + 1, 1)
    # The levels at t = 0 from the start positions, in numpy: the run is 0.05 s long and every
    # obstacle is far, so each row's minimum is its start level over the nearest obstacle.
    d = s.to_dict()
    starts = np.array([[0.0, 0.0]] + [f["initial_state"][:2] for f in d["followers"]])
    levels = np.empty((Q + 1, M))
    for j, o in enumerate(d["obstacles"]):
        e = tvset.Ellipse(o["center"], o["a"], o["b"], o["phi"])
        levels[:, j] = e.level(starts)
    np.testing.assert_allclose(r.min_level[:, 0], levels.min(axis=1), rtol=1e-12)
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
