"""tvset.simulate's recorded arrays are numpy views of buffers that go back to a pool when
numpy frees them, and the next run records into them (no page faults for its recording).
Checked here: a freed buffer is reused (the same memory); a buffer that any array or view
still refers to never is, and what it holds stays as it was; results recorded into reused
buffers are the fresh results bit for bit (a run after ``recycled_buffers(clear=True)``
gives the fresh ones), whatever ran in the buffers before (other policies, lengths and
strides, arrays written to by the user); ``simulate_many``'s runs take from the pool and
give back to it too, in both forms; and the arrays stay ordinary arrays (writable,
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
    """A pool full of older buffers that no later run can use (over its 32 MB, from runs of
    another length) makes room for the last freed: the next run of their length records into
    one of them."""

    def flood():
        # 30 runs of 8,001 records, about 1.4 MB each: more than the pool keeps, and too
        # large for the short runs below (a buffer is taken only up to twice the length).
        longer = [tvset.simulate(paper, t_end=80.0) for _ in range(30)]
        del longer
        gc.collect()

    # The pool flooded first, so that the runs below get new buffers; then flooded again
    # with them held.
    flood()
    held = [tvset.simulate(paper, t_end=5.41) for _ in range(17)]
    flood()
    freed = {address(r.states) for r in held}
    del held
    gc.collect()
    # (Allocations of the same size, which malloc would serve from the freed buffers it has.)
    blockers = [np.empty(542 * 2 * 4) for _ in range(24)]
    again = tvset.simulate(paper, t_end=5.41)
    assert address(again.states) in freed, "the last freed states buffers were not kept"
    assert len(blockers) == 24


def test_batches_record_into_freed_buffers_and_free_theirs_to_the_pool(paper):
    """``simulate_many``'s runs take the pool's buffers and their results give theirs back
    (the list form), and a stacked batch's arrays serve the next stacked batch of their
    size (the same memory)."""
    r = tvset.simulate(paper, t_end=5.33)
    where = address(r.states)
    del r
    gc.collect()
    blockers = [np.empty(534 * 2 * 4) for _ in range(4)]
    (listed,) = tvset.simulate_many([paper], t_end=5.33, threads=1)
    assert address(listed.states) == where, "the batch's run did not record into the freed buffer"
    del listed
    gc.collect()
    blockers += [np.empty(534 * 2 * 4) for _ in range(4)]
    again = tvset.simulate(paper, t_end=5.33)
    assert address(again.states) == where, "the batch's result did not give its buffer back"
    # Stacked: 3 runs of 534 records, arrays (3, 534, 2, 4).
    batch = tvset.simulate_many([paper] * 3, t_end=5.33, stack=True)
    stacked = address(batch.states)
    del batch
    gc.collect()
    blockers += [np.empty(3 * 534 * 2 * 4) for _ in range(4)]
    batch = tvset.simulate_many([paper] * 3, t_end=5.33, stack=True)
    assert address(batch.states) == stacked, "the freed stacked states were not reused"
    assert bits(batch[2]) == bits(again)


def test_recycled_buffers_reports_and_clears_the_pool(paper):
    gc.collect()
    tvset.recycled_buffers(clear=True)
    assert tvset.recycled_buffers() == {"buffers": 0, "bytes": 0}
    r = tvset.simulate(paper, t_end=2.0)  # 201 records of 2 followers
    sizes = [getattr(r, name).nbytes for name in ARRAYS]
    del r
    gc.collect()
    # Each of the seven buffers holds exactly its array (the run allocated them to size).
    assert tvset.recycled_buffers() == {"buffers": 7, "bytes": sum(sizes)}
    assert tvset.recycled_buffers(clear=True) == {"buffers": 7, "bytes": sum(sizes)}
    assert tvset.recycled_buffers() == {"buffers": 0, "bytes": 0}
    with pytest.raises(TypeError):
        tvset.recycled_buffers(clear="yes")


def test_the_pool_keeps_at_most_512_buffers_of_a_dtype(paper):
    """110 runs freed at once give 550 float64 buffers (five a run) and 110 each of uint8 and
    int32: the pool keeps the last 512 float64 ones and all the others (their bytes are far
    under its 32 MB)."""
    gc.collect()
    tvset.recycled_buffers(clear=True)
    held = [tvset.simulate(paper, t_end=0.05) for _ in range(110)]
    del held
    gc.collect()
    assert tvset.recycled_buffers()["buffers"] == 512 + 110 + 110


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
    """Each run's result (its buffers reused from the runs before, freed or scribbled on,
    through ``simulate`` and both forms of ``simulate_many``) against the same run in fresh
    buffers (the pool emptied first)."""
    for policy, every, t_end, scribble, keep in runs:
        opts = dict(t_end=t_end, policy=policy, record_every=every)
        tvset.recycled_buffers(clear=True)
        want = bits(tvset.simulate(paper, **opts))
        held = [tvset.simulate(paper, **opts) for _ in range(2)]
        held += tvset.simulate_many([paper] * 2, threads=2, **opts)
        held += list(tvset.simulate_many([paper] * 2, threads=1, stack=True, **opts))
        assert [bits(r) for r in held] == [want] * 6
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
