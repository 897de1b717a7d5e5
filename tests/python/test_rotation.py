"""Rotation direction from Python: ``omega`` / ``speed`` / ``direction`` in the scenario schema,
and the supervisor's automatic choice of side."""

from __future__ import annotations

import math

import numpy as np
import pytest

import tvset


def paper_dict() -> dict:
    return tvset.Scenario.paper().to_dict()


def perimeter(a: float, b: float, n: int = 4096) -> float:
    """Trapezoidal rule on the periodic integrand: geometric convergence, an independent value."""
    t = np.arange(n) * (2 * math.pi / n)
    return float(np.hypot(a * np.sin(t), b * np.cos(t)).sum() * (2 * math.pi / n))


def test_speed_sets_the_rate_from_the_perimeter():
    """``speed`` alone: ω = 2π v / C (mean speed along the cycle), direction ``auto``."""
    d = paper_dict()
    for o, v in zip(d["obstacles"], [0.5, 1.0, 2.5]):
        del o["omega"]
        o["speed"] = v
    s = tvset.Scenario.from_dict(d)
    for o, c, v in zip(s.obstacles, s.limit_cycles, [0.5, 1.0, 2.5]):
        assert o["speed"] == v and o["omega"] is None and o["direction"] is None
        want = 2 * math.pi * v / perimeter(o["a"], o["b"])
        assert c.omega == pytest.approx(want, rel=1e-12)


def test_direction_names_and_errors():
    d = paper_dict()
    d["obstacles"][0].update(omega=0.75, direction="cw")
    d["obstacles"][1].update(omega=0.32, direction="ccw")
    d["obstacles"][2].update(omega=0.22, direction="auto")
    s = tvset.Scenario.from_dict(d)
    assert [o["direction"] for o in s.obstacles] == ["cw", "ccw", "auto"]
    assert [c.omega for c in s.limit_cycles] == [-0.75, 0.32, 0.22]
    # Round trip keeps the fields.
    assert tvset.Scenario.from_json(s.to_json()) == s
    assert tvset.Scenario.from_toml(s.to_toml()) == s

    bad = [
        ({"direction": "sideways"}, ["obstacles[0].direction", "sideways"]),
        ({"speed": 1.0}, ["obstacles[0].speed", "not both"]),
        ({"omega": -0.75, "direction": "auto"}, ["obstacles[0].omega", "-0.75", "magnitude"]),
        ({"omega": None}, ["obstacles[0].omega"]),
    ]
    for change, words in bad:
        d = paper_dict()
        d["obstacles"][0].update(change)
        if d["obstacles"][0]["omega"] is None:
            del d["obstacles"][0]["omega"]
        with pytest.raises(tvset.ScenarioError) as info:
            tvset.Scenario.from_dict(d).validate()
        assert isinstance(info.value, ValueError)
        for w in words:
            assert w in str(info.value), (change, str(info.value))


def turning_signs(r, s, vehicle: int) -> dict:
    """Per obstacle, the set of signs of (p − c) × v while ``vehicle`` (0 = leader) is on its cycle."""
    centers = [o["center"] for o in s.obstacles]
    on = r.modes[:, vehicle] == 2
    if vehicle == 0:
        p, v = r.leader[:, :2], r.leader[:, 2:4]
    else:
        p, v = r.states[:, vehicle - 1, :2], r.states[:, vehicle - 1, 2:4]
    out: dict = {}
    for j, c in enumerate(centers):
        rows = on & (r.mode_obstacles[:, vehicle] == j)
        cross = (p[rows, 0] - c[0]) * v[rows, 1] - (p[rows, 1] - c[1]) * v[rows, 0]
        if cross.size:
            out[j] = set(np.sign(cross).tolist())
    return out


def test_auto_on_the_paper_preset_is_safe_and_keeps_one_side():
    """The paper preset with every obstacle ``auto``: safe (min l ≥ −1e-6 everywhere), every
    vehicle rejoins, and each encounter turns one way only (a single sign of the angular
    momentum about the obstacle's centre while on the cycle)."""
    d = paper_dict()
    for o in d["obstacles"]:
        o.update(omega=abs(o["omega"]), direction="auto")
    s = tvset.Scenario.from_dict(d)
    r = tvset.simulate(s)
    assert r.min_level.min() >= -1e-6
    assert not r.blocked.any()
    assert (r.modes[-1] == 0).all()
    assert r.final_formation_error < 1e-6
    met = 0
    for vehicle in range(s.n_followers + 1):
        for j, signs in turning_signs(r, s, vehicle).items():
            assert len(signs) == 1, (vehicle, j, signs)
            met += 1
    assert met >= 3
