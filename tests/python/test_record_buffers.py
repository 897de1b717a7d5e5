"""tvset.simulate's recorded arrays are numpy views of buffers that go back to a pool when
numpy frees them, and the next run records into them (no page faults for its recording).
Checked here: a freed buffer is reused (the same memory); a buffer that any array or view
still refers to never is, and what it holds stays as it was; results recorded into reused
buffers are the fresh results bit for bit (``simulate_many``, whose runs take no pooled
buffer, gives the fresh ones), whatever ran in the buffers before (other policies, lengths
and strides, arrays written to by the user); and the arrays stay ordinary arrays (writable,
picklable, with the recording's shapes and dtypes)."""

from __future__ import annotations

import gc
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tvset

ARRAYS = ("t", "states", "leader", "controls", "modes", "mode_obstacles", "formation_error")


def address(a: np.ndarray) -> int:
    return a.__array_interface__["data"][0]


def bits(r: tvset.SimResult) -> dict:
    """Every recorded array and metric as raw bytes (so -0.0, NaN payloads and dtypes count)."""
    out = {name: (getattr(r, name).dtype.str, getattr(r, name).shape, getattr(r, name).tobytes()) for name in ARRAYS}
    for name in ("min_level", "peak_control", "control_energy", "switches", "blocked"):
        out[name] = getattr(r, name).tobytes()
    out["events"] = repr(r.events)
    out["final"] = repr(r.final_formation_error)
    return out


@pytest.fixture(scope="module")
def paper() -> tvset.Scenario:
    return tvset.Scenario.paper()


def test_a_freed_recording_is_recorded_into_again(paper):
    # The states (the largest array: the run's other freed buffers are too small for them),
    # of a length no other test records; the pool takes the smallest buffer that fits and,
    # of equal ones, the last freed: whatever other tests left in it, the run takes this one.
    r = tvset.simulate(paper, t_end=5.37)
    where = address(r.states)
    del r
    gc.collect()
    # (Allocations of the same size, which malloc would serve from the freed buffer were it
    # back with malloc: the run records into it only if the pool kept it.)
    blockers = [np.empty(538 * 2 * 4) for _ in range(4)]  # the states: 538 records of 2 x 4
    again = tvset.simulate(paper, t_end=5.37)
    assert address(again.states) == where, "the freed states buffer was not reused"
    assert all(address(b) != where for b in blockers)


def test_the_pool_keeps_the_last_freed_buffers(paper):
    """A pool full of older buffers that no later run can use (16 per dtype, the most it
    keeps, from runs of another length) makes room for the last freed: the next run of their
    length records into one of them."""
    # Runs of a length of their own, holding every pooled buffer they could have used, so
    # that their buffers are new; then the pool filled with other runs' buffers.
    held = [tvset.simulate(paper, t_end=5.41) for _ in range(17)]
    fillers = [tvset.simulate(paper, t_end=30.0) for _ in range(4)]  # 4 x 5 float64 buffers
    del fillers
    gc.collect()
    freed = {address(r.states) for r in held}
    del held
    gc.collect()
    # (Allocations of the same size, which malloc would serve from the freed buffers it has.)
    blockers = [np.empty(542 * 2 * 4) for _ in range(24)]
    again = tvset.simulate(paper, t_end=5.41)
    assert address(again.states) in freed, "the last freed states buffers were not kept"
    assert len(blockers) == 24


def test_a_buffer_still_referred_to_is_never_reused(paper):
    first = tvset.simulate(paper, t_end=5.0)
    view = first.states[3:, 1]
    kept = first.controls
    snapshot = (view.copy(), kept.copy())
    addresses = {address(view.base if isinstance(view.base, np.ndarray) else view), address(kept)}
    del first
    gc.collect()
    # Runs of the same size, which would take those buffers if they were free.
    later = [tvset.simulate(paper, t_end=5.0, policy=p) for p in ("paper", "guarded", "paper")]
    assert np.array_equal(view, snapshot[0]) and np.array_equal(kept, snapshot[1])
    assert view.tobytes() == snapshot[0].tobytes() and kept.tobytes() == snapshot[1].tobytes()
    for r in later:
        for name in ARRAYS:
            a = getattr(r, name)
            lo, hi = address(a), address(a) + a.nbytes
            for base in addresses:
                assert not (lo <= base < hi), f"{name} records over a buffer still in use"


@settings(max_examples=12, deadline=None)
@given(
    runs=st.lists(
        st.tuples(
            st.sampled_from(["paper", "guarded"]),
            st.sampled_from([1, 2, 7, 0]),
            st.floats(0.5, 6.0),
            st.booleans(),
            st.booleans(),
        ),
        min_size=2,
        max_size=5,
    )
)
def test_runs_into_reused_buffers_are_the_fresh_runs(paper, runs):
    """Each run's result (its buffers reused from the runs before, freed or scribbled on)
    against the same run in fresh buffers (``simulate_many`` takes none from the pool)."""
    for policy, every, t_end, scribble, keep in runs:
        held = [tvset.simulate(paper, t_end=t_end, policy=policy, record_every=every) for _ in range(2)]
        want = bits(tvset.simulate_many([paper], t_end=t_end, policy=policy, record_every=every, threads=1)[0])
        assert bits(held[0]) == want and bits(held[1]) == want
        if scribble:
            for r in held:
                for name in ARRAYS:
                    a = getattr(r, name)
                    a[...] = 7 if a.dtype.kind in "iu" else np.nan
        if not keep:
            del held
            gc.collect()
        again = tvset.simulate(paper, t_end=t_end, policy=policy, record_every=every)
        assert bits(again) == want


def test_recorded_arrays_are_plain_arrays(paper):
    r = tvset.simulate(paper, t_end=2.0)
    for name in ARRAYS:
        a = getattr(r, name)
        assert a.flags.c_contiguous and a.flags.writeable and a.flags.aligned, name
        back = pickle.loads(pickle.dumps(a))
        assert back.dtype == a.dtype and back.tobytes() == a.tobytes(), name
    assert r.states.shape == (201, 2, 4) and r.modes.dtype == np.uint8 and r.mode_obstacles.dtype == np.int32
    back = pickle.loads(pickle.dumps(r))
    assert bits(back) == bits(r)
