"""simulate_many's stacked form (BatchResult) and its progress reports and cancellation."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

import tvset
from tvset._result import _ARRAYS, _record_count

BASE = tvset.Scenario.paper()


def variants(k: int, followers: int = 2):
    """The paper preset with different initial states and gains (same shapes)."""
    out = []
    for i in range(k):
        d = BASE.to_dict()
        d["followers"] = d["followers"][:followers]
        d["followers"][0]["initial_state"][0] -= 0.5 * i
        d["followers"][-1]["initial_state"][3] += 0.2 * i
        d["controller"]["gamma"] = 0.1 + 0.05 * (i % 5)
        d["controller"]["c0"] = 0.2 + 0.1 * i
        out.append(tvset.Scenario.from_dict(d))
    return out


def bits_equal(a: np.ndarray, b: np.ndarray) -> bool:
    """Same dtype, shape and bytes (NaN equal to itself, -0.0 not equal to 0.0)."""
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


# --------------------------------------------------------------------------- stacked results


@pytest.mark.parametrize("threads", [1, 2, None])
def test_stacked_arrays_equal_the_individual_runs_exactly(threads):
    scenarios = variants(5)
    opts = dict(t_end=12.0, record_every=3)
    batch = tvset.simulate_many(scenarios, threads=threads, stack=True, **opts)
    single = [tvset.simulate(s, **opts) for s in scenarios]
    assert isinstance(batch, tvset.BatchResult) and len(batch) == 5
    n = len(single[0].t)
    assert batch.states.shape == (5, n, 2, 4) and batch.min_level.shape == (5, 3, 3)
    for name in _ARRAYS:
        stacked = getattr(batch, name)
        assert stacked.shape == (5,) + getattr(single[0], name).shape, name
        for k, r in enumerate(single):
            assert bits_equal(stacked[k], getattr(r, name)), (name, k)
    assert batch.final_formation_error.tolist() == [r.final_formation_error for r in single]
    assert batch.dt.tolist() == [r.dt for r in single]
    assert batch.policy == [r.policy for r in single]
    assert batch.events == [r.events for r in single]
    assert (batch.q, batch.m) == (2, 3)
    assert batch.scenarios == scenarios
    # Back to single runs: equal (==) to simulate's, also through negative indices.
    assert [batch[k] == r for k, r in enumerate(single)] == [True] * 5
    assert batch[-1] == single[-1]
    assert list(batch) == single
    # The list form is unchanged, and stacking it gives the same arrays.
    listed = tvset.simulate_many(scenarios, threads=threads, **opts)
    assert isinstance(listed, list) and listed == single
    again = tvset.BatchResult(listed)
    assert all(bits_equal(getattr(again, k), getattr(batch, k)) for k in _ARRAYS)
    assert repr(batch) == f"BatchResult(runs=5, n={n}, q=2, m=3)"


def with_options(s: tvset.Scenario, **simulation) -> tvset.Scenario:
    d = s.to_dict()
    d["simulation"].update(simulation)
    return tvset.Scenario.from_dict(d)


@pytest.mark.parametrize("threads", [1, 2])
def test_stacked_runs_of_several_option_groups_keep_their_order(threads):
    """Scenarios whose own options differ run as separate groups (dt 0.01 for 2 s and dt
    0.02 for 4 s: 201 records each), interleaved: each run's rows land in its own slot, as
    the list form (each run alone) has them."""
    v = variants(6)
    scenarios = [with_options(s, **(dict(dt=0.01, t_end=2.0) if k % 2 == 0 else dict(dt=0.02, t_end=4.0))) for k, s in enumerate(v)]
    batch = tvset.simulate_many(scenarios, threads=threads, stack=True)
    listed = [tvset.simulate(s) for s in scenarios]
    assert batch.t.shape == (6, 201) and batch.dt.tolist() == [0.01, 0.02] * 3
    for name in _ARRAYS:
        for k, r in enumerate(listed):
            assert bits_equal(getattr(batch, name)[k], getattr(r, name)), (name, k)
    assert batch.events == [r.events for r in listed]
    assert batch.final_formation_error.tolist() == [r.final_formation_error for r in listed]
    # The binding's own check, before any run (tvset.simulate_many checks the same first).
    calls = []
    longer = with_options(v[0], dt=0.01, t_end=3.0)
    with pytest.raises(tvset.InvalidParameterError, match=r"`scenarios\[6\]\.t` = 301 records: the same number of recorded times .* \(201\)"):
        tvset._tvset.simulate_many_arrays(scenarios + [longer], stack=True, progress=lambda d, n: calls.append(d))
    assert calls == []


def test_a_failing_middle_run_of_a_stacked_batch_is_named():
    d = BASE.to_dict()
    d["controller"]["c0"] = 500.0  # c0 dt = 5: RK4 of the closed loop diverges
    unstable = tvset.Scenario.from_dict(d)
    v = variants(4)
    with pytest.raises(tvset.SimulationError, match=r"^scenarios\[2\]: simulation diverged at t = .*follower 0"):
        tvset.simulate_many(v[:2] + [unstable] + v[2:], t_end=1.0, threads=2, stack=True)
    # The batch after it is whole.
    batch = tvset.simulate_many(v, t_end=1.0, threads=2, stack=True)
    assert list(batch) == [tvset.simulate(s, t_end=1.0) for s in v]


def test_stacking_needs_the_same_shapes_and_names_the_field():
    two, three = variants(2, followers=2), variants(1, followers=2)
    d = BASE.to_dict()
    d["followers"].append({"offset": [-8.0, -6.0], "initial_state": [-25.0, -8.0, 0.0, 0.0]})
    more_followers = tvset.Scenario.from_dict(d)
    d = BASE.to_dict()
    d["obstacles"] = d["obstacles"][:2]
    fewer_obstacles = tvset.Scenario.from_dict(d)
    with pytest.raises(tvset.InvalidParameterError, match=r"`scenarios\[2\]\.q` = 3: the same number of followers as scenarios\[0\] \(2\)"):
        tvset.simulate_many(two + [more_followers], t_end=1.0, stack=True)
    with pytest.raises(tvset.InvalidParameterError, match=r"`scenarios\[1\]\.m` = 2: the same number of obstacles as scenarios\[0\] \(3\)"):
        tvset.simulate_many(three + [fewer_obstacles], t_end=1.0, stack=True)
    # Different t_end: known only from each scenario's own simulation settings.
    d = BASE.to_dict()
    d["simulation"]["t_end"] = 3.0
    shorter = tvset.Scenario.from_dict(d)
    calls = []
    with pytest.raises(tvset.InvalidParameterError, match=r"`scenarios\[1\]\.t` = 301 records: the same number of recorded times") as info:
        tvset.simulate_many([BASE, shorter], dt=0.01, stack=True, progress=lambda d, n: calls.append(d))
    assert "t_end" in str(info.value) and "(8001)" in str(info.value)
    # Found before any run: the progress callback was never called.
    assert calls == []
    # The list form takes mixed shapes.
    mixed = tvset.simulate_many(two + [more_followers], t_end=1.0)
    assert [r.q for r in mixed] == [2, 2, 3]
    with pytest.raises(tvset.InvalidParameterError, match=r"`results\[2\]\.q` = 3"):
        tvset.BatchResult(mixed)
    with pytest.raises(tvset.InvalidParameterError, match=r"`results\[1\]\.t` = 11 records: .* as results\[0\] \(101\)"):
        tvset.BatchResult([mixed[0], tvset.simulate(BASE, t_end=0.5, record_every=5)])
    with pytest.raises(tvset.InvalidParameterError, match="`scenarios` = \\[\\]"):
        tvset.simulate_many([], stack=True)
    with pytest.raises(tvset.InvalidParameterError, match="return_errors"):
        tvset.simulate_many(two, t_end=1.0, stack=True, return_errors=True)
    with pytest.raises(TypeError, match="stack must be a bool"):
        tvset.simulate_many(two, t_end=1.0, stack=1)
    # numpy booleans are bools here as in the binding's arguments (parallel=np.True_).
    stacked = tvset.simulate_many(two, t_end=1.0, stack=np.bool_(True), return_errors=np.bool_(False))
    assert isinstance(stacked, tvset.BatchResult)
    listed = tvset.simulate_many(two, t_end=1.0, stack=np.array(False), return_errors=np.True_)
    assert isinstance(listed, list) and listed[0] == stacked[0]
    with pytest.raises(TypeError, match="return_errors must be a bool, got str"):
        tvset.simulate_many(two, t_end=1.0, return_errors="yes")


def test_a_failing_run_raises_in_the_stacked_form():
    with pytest.raises(tvset.InvalidParameterError, match=r"scenarios\[0\]: .*dt"):
        tvset.simulate_many(variants(2), t_end=1.0, dt=-1.0, stack=True)


def test_any_iterable_of_scenarios_gives_one_result_each():
    # A generator is read once (it once came back as an empty list: the binding consumed it).
    s = tvset.Scenario.paper()
    listed = tvset.simulate_many([s, s, s], t_end=0.5)
    for form in ((x for x in [s, s, s]), map(lambda x: x, [s, s, s]), (s, s, s)):
        got = tvset.simulate_many(form, t_end=0.5)
        assert len(got) == 3 and all(a == b for a, b in zip(got, listed))
    stacked = tvset.simulate_many((x for x in [s, s]), t_end=0.5, stack=True)
    assert stacked.states.shape[0] == 2
    with pytest.raises(TypeError, match="scenarios must be a sequence of tvset.Scenario, got Scenario"):
        tvset.simulate_many(s, t_end=0.5)


def test_batch_indexing():
    batch = tvset.simulate_many(variants(3), t_end=1.0, stack=True)
    with pytest.raises(IndexError, match="out of range"):
        batch[3]
    with pytest.raises(IndexError):
        batch[-4]
    with pytest.raises(TypeError, match="integer"):
        batch[1.0]  # type: ignore[index]
    assert batch[np.int64(2)] == batch[-1]


# --------------------------------------------------------------------------- progress


def test_progress_callback_is_monotone_ends_at_total_on_the_calling_thread():
    scenarios = variants(6) * 8
    calls = []
    caller = threading.get_ident()

    def progress(done, total):
        calls.append((done, total, threading.get_ident()))

    t0 = time.perf_counter()
    out = tvset.simulate_many(scenarios, t_end=40.0, record_every=0, threads=2, progress=progress)
    elapsed = time.perf_counter() - t0
    assert len(out) == len(scenarios)
    assert calls, "never called"
    done = [c[0] for c in calls]
    assert all(b > a for a, b in zip(done, done[1:])), done
    assert done[-1] == len(scenarios)
    assert {c[1] for c in calls} == {len(scenarios)}
    assert {c[2] for c in calls} == {caller}
    if elapsed > 0.35:
        # Reported while running (every 0.1 s), not only at the end.
        assert len(calls) >= 2, (elapsed, calls)
    # A batch shorter than one poll: one call, at the end.
    short = []
    tvset.simulate_many(variants(2), t_end=0.5, progress=lambda d, n: short.append((d, n)))
    assert short == [(2, 2)]


def test_progress_true_writes_a_line_to_stderr(capfd):
    tvset.simulate_many(variants(3), t_end=0.5, progress=True)
    out, err = capfd.readouterr()
    assert out == ""
    last = err.strip().splitlines()[-1]
    assert "3/3 scenarios" in last and "elapsed" in last and "ETA" in last, err
    tvset.simulate_many(variants(3), t_end=0.5)
    tvset.simulate_many(variants(3), t_end=0.5, progress=False)
    assert capfd.readouterr() == ("", "")


def test_an_exception_in_the_callback_cancels_the_batch_and_propagates():
    calls = []

    def progress(done, total):
        calls.append(done)
        raise RuntimeError("stop here")

    scenarios = variants(4) * 300
    t0 = time.perf_counter()
    with pytest.raises(RuntimeError, match="stop here"):
        tvset.simulate_many(scenarios, t_end=80.0, record_every=0, threads=1, progress=progress)
    assert len(calls) == 1 and calls[0] < len(scenarios)
    # Cancelled: far fewer than the 1,200 runs (some milliseconds each) were made.
    assert time.perf_counter() - t0 < 3.0


def test_progress_must_be_a_bool_or_a_callable():
    with pytest.raises(TypeError, match="progress must be a bool or a callable"):
        tvset.simulate_many(variants(1), t_end=0.5, progress="yes")
    with pytest.raises(TypeError, match="progress must be a callable"):
        tvset._tvset.simulate_many_arrays(variants(1), t_end=0.5, progress=3)


def test_ctrl_c_cancels_the_batch():
    """SIGINT during a long batch: KeyboardInterrupt from simulate_many, soon, with the
    scenarios not yet started skipped (in a subprocess: a stray SIGINT would stop pytest)."""
    prog = textwrap.dedent(
        """
        import os, signal, threading, time, tvset
        s = tvset.Scenario.paper()
        seen = [0]
        def progress(done, total):
            seen[0] = done
        threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
        t0 = time.perf_counter()
        try:
            tvset.simulate_many([s] * 2000, t_end=80.0, record_every=0, threads=1, progress=progress)
        except KeyboardInterrupt:
            print("KeyboardInterrupt", round(time.perf_counter() - t0, 3), seen[0])
        """
    )
    out = subprocess.run([sys.executable, "-c", prog], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    word, elapsed, done = out.stdout.split()
    assert word == "KeyboardInterrupt"
    # 2,000 runs take seconds at least; the interrupted batch stops within a poll or two.
    assert float(elapsed) < 3.0 and int(done) < 2000, out.stdout


@pytest.mark.parametrize("t_end", [0.0, 0.004, 0.005, 0.015, 0.025, 0.1, 0.125, 0.3, 1.0, 1.2345, 2.5])
@pytest.mark.parametrize("dt", [0.01, 0.02, 0.05, 0.1])
@pytest.mark.parametrize("record_every", [0, 1, 2, 3, 7])
def test_record_count_is_the_runs_number_of_records(t_end, dt, record_every):
    # The count simulate_many(stack=True) checks before running is len(result.t), also at the
    # half-way points of t_end / dt (0.005 / 0.01, 0.025 / 0.05, ...: rounded half away from zero).
    s = tvset.Scenario.grid(1)
    r = tvset.simulate(s, t_end=t_end, dt=dt, record_every=record_every)
    assert _record_count(s, t_end, dt, record_every) == len(r.t)


def test_record_count_leaves_bad_options_to_the_run():
    for args in [(-1.0, 0.01, 1), (1.0, 0.0, 1), (float("nan"), 0.01, 1), (float("inf"), 0.01, 1), (1.0, 0.01, -1), ("1", 0.01, 1), (1.0, 0.01, True), (1e20, 1e-3, 1)]:
        assert _record_count(tvset.Scenario.grid(1), *args) is None, args
