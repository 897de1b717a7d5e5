"""Determinism from Python: a scenario gives bit-identical results (every array of the
SimResult, the events and the scalars) run to run, in a fresh interpreter, with and without
parallel stepping, and through ``simulate_many`` (any number of threads) versus individual
``simulate`` calls."""

from __future__ import annotations

import hashlib
import struct
import subprocess
import sys

import numpy as np
import pytest

import tvset
from tvset._result import _ARRAYS


def fingerprint(r: tvset.SimResult) -> str:
    """A hash of every byte of every array (with its dtype and shape), the events and the
    scalars: equal fingerprints mean bit-identical results."""
    h = hashlib.sha256()
    for name in _ARRAYS:
        a = getattr(r, name)
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(np.ascontiguousarray(a).tobytes())
    for e in r.events:
        h.update(repr((struct.pack("<d", e["t"]), e["vehicle"], e["kind"], e["obstacle"])).encode())
    h.update(struct.pack("<dd", r.final_formation_error, r.dt))
    h.update(f"{r.policy}:{r.q}:{r.m}".encode())
    return h.hexdigest()


def assert_bit_identical(a: tvset.SimResult, b: tvset.SimResult, what: str) -> None:
    for name in _ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, f"{what}: {name} layout"
        assert x.tobytes() == y.tobytes(), f"{what}: {name} differs"
    assert a.events == b.events, f"{what}: events differ"
    assert struct.pack("<d", a.final_formation_error) == struct.pack("<d", b.final_formation_error), what
    assert fingerprint(a) == fingerprint(b)


@pytest.fixture(scope="module")
def paper() -> tvset.Scenario:
    return tvset.Scenario.paper()


def crowd(q: int = 300) -> tvset.Scenario:
    """The paper's scenario with ``q`` followers: its two, then a grid of followers far from
    every obstacle. From 256 followers on (``PARALLEL_MIN_FOLLOWERS``) ``parallel=True``
    really steps them on several threads."""
    d = tvset.Scenario.paper().to_dict()
    for i in range(q - len(d["followers"])):
        row, col = divmod(i, 20)
        offset = [-30.0 - 0.7 * col, 12.0 + 0.7 * row]
        d["followers"].append({"offset": offset, "initial_state": [offset[0] - 1.0, offset[1] + 0.5, 0.3, -0.2]})
    return tvset.Scenario.from_dict(d)


def variants(n: int = 6):
    """Variations of the paper's scenario (initial states, gains) and one that fails."""
    out = []
    for k in range(n):
        d = tvset.Scenario.paper().to_dict()
        d["followers"][0]["initial_state"][0] -= 0.5 * k
        d["followers"][1]["initial_state"][3] += 0.2 * k
        d["controller"]["gamma"] = 0.1 + 0.05 * k
        d["controller"]["c0"] = 0.2 + 0.1 * k
        out.append(tvset.Scenario.from_dict(d))
    return out


def test_run_to_run_bit_identical(paper):
    """Two runs of the paper's scenario through its avoidance manoeuvres are bit-identical."""
    a = tvset.simulate(paper, t_end=40.0)
    b = tvset.simulate(paper, t_end=40.0)
    assert len(a.events) >= 4  # the run exercises the supervisor
    assert_bit_identical(a, b, "run to run")


def test_fresh_interpreter_gives_the_same_bits(paper):
    """A run in another process (fresh state, fresh thread pool) has the same fingerprint."""
    here = fingerprint(tvset.simulate(paper, t_end=40.0, policy="paper", record_every=7))
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); import tvset, test_determinism as t; "
        "print(t.fingerprint(tvset.simulate(tvset.Scenario.paper(), t_end=40.0, policy='paper', record_every=7)))"
    )
    import os

    out = subprocess.run(
        [sys.executable, "-c", code, os.path.dirname(__file__)], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == here


@pytest.mark.parametrize("policy", ["guarded", "paper"])
def test_parallel_stepping_is_bit_identical(policy):
    """``parallel=True`` with 300 followers (above the threshold where the core really splits
    the followers over threads) gives the sequential run's bits, twice."""
    s = crowd(300)
    seq = tvset.simulate(s, t_end=4.0, policy=policy, record_every=5)
    par = tvset.simulate(s, t_end=4.0, policy=policy, record_every=5, parallel=True)
    again = tvset.simulate(s, t_end=4.0, policy=policy, record_every=5, parallel=True)
    assert seq.states.shape == (seq.t.shape[0], 300, 4)
    assert_bit_identical(seq, par, "parallel vs sequential")
    assert_bit_identical(par, again, "parallel run to run")


def test_parallel_flag_on_a_small_scenario_changes_nothing(paper):
    assert_bit_identical(
        tvset.simulate(paper, t_end=30.0), tvset.simulate(paper, t_end=30.0, parallel=True), "paper, parallel"
    )


@pytest.mark.parametrize("threads", [None, 1, 2, 3])
def test_simulate_many_equals_individual_runs(threads):
    """simulate_many gives, in order, exactly what simulate gives for each scenario alone,
    whatever the number of threads."""
    scenarios = variants(6)
    many = tvset.simulate_many(scenarios, t_end=25.0, record_every=3, threads=threads)
    assert len(many) == len(scenarios)
    for i, (s, r) in enumerate(zip(scenarios, many)):
        assert r.scenario == s
        assert_bit_identical(r, tvset.simulate(s, t_end=25.0, record_every=3), f"scenario {i}")


def test_simulate_many_uses_each_scenarios_own_defaults():
    """With no options, each scenario runs with its own ``simulation`` settings, as simulate."""
    a, b = variants(2)
    da = a.to_dict()
    da["simulation"].update(t_end=3.0, dt=0.02, record_every=2)
    db = b.to_dict()
    db["simulation"].update(t_end=5.0, dt=0.01, record_every=1)
    a, b = tvset.Scenario.from_dict(da), tvset.Scenario.from_dict(db)
    ra, rb = tvset.simulate_many([a, b])
    assert_bit_identical(ra, tvset.simulate(a), "own defaults a")
    assert_bit_identical(rb, tvset.simulate(b), "own defaults b")
    assert ra.t[-1] == 3.0 and rb.t[-1] == 5.0


def test_simulate_many_failures_match_simulate():
    """A failing scenario (run options that diverge or are invalid) fails in simulate_many
    with simulate's exception class and message; the others are unaffected."""
    good = variants(2)
    with pytest.raises(tvset.InvalidParameterError) as single:
        tvset.simulate(good[0], t_end=1.0, dt=-1.0)
    with pytest.raises(tvset.InvalidParameterError) as many:
        tvset.simulate_many(good, t_end=1.0, dt=-1.0)
    assert str(many.value) == f"scenarios[0]: {single.value}"
    out = tvset.simulate_many(good, t_end=1.0, dt=-1.0, return_errors=True)
    assert all(type(e) is tvset.InvalidParameterError and str(e) == str(single.value) for e in out)
    assert tvset.simulate_many([]) == []
