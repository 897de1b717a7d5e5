#!/usr/bin/env python3
"""tvset against straightforward numpy, the same work measured in one run (issue 5).

    python benches/bench_python.py [--quick]

(a) The paper preset, t in [0, 80] at dt = 0.01 (8,000 RK4 steps of 2 followers), three ways:
    (a1) the same work on both sides, the literal paper policy: ``tvset.simulate(paper,
         policy="paper")`` against ``tests/python/paper_policy_reference.py``, the independent
         scalar implementation of leader, followers and supervisor in plain Python floats that
         the test suite checks tvset against (the two agree bit for bit, asserted here);
    (a2) the same work on both sides, the formation alone: tvset on the preset with its
         obstacles removed against a scalar per-step Python/numpy implementation of the
         nominal formation controller (eq 11 with eqs 30-33) and RK4, small numpy arrays per
         vehicle (final states asserted equal bit for bit), tvset recording every step and,
         closer to the numpy side, which keeps only the final states, recording the first and
         the last step only (``record_every=8000``);
    (a3) ``tvset.simulate(paper)`` with the default (guarded) supervisor against that nominal
         numpy implementation, which does strictly less work (no obstacles, no supervisor).
(b) ``FormationController.control`` on 1,000,000 rows against the vectorized numpy expression
    of eq 11 (the generic form of tests/python/numpy_reference.py).
    Measured twice: with the default thread pool (batches from 65,536 rows are spread over
    rayon's threads, one per core) and, in a subprocess with ``RAYON_NUM_THREADS=1``, on one
    thread -- each against its own numpy run in the same process.
(c) A formation of 100,000 followers without obstacles, ``n`` RK4 steps: a numpy RK4
    vectorized over the followers against ``tvset.simulate`` (recording nothing), sequential
    and parallel.
(d) ``tvset.simulate_many`` of 64 variants of the paper preset (t in [0, 20], recording
    every step): the list of ``SimResult`` against ``stack=True`` (one ``BatchResult``), and
    the list stacked by hand with ``numpy.stack`` -- the cost of the stacked form; and on one
    thread, ``stack=True`` against a loop of ``tvset.simulate`` calls -- the batch's cost per
    run.

(e) ``tvset.Onboard.control`` called once per period from Python, fed the 8,000 measured states
    of a loop it closed on zero-order-hold double integrators (the plant is not timed): the paper
    formation without obstacles (``hold="sample"``) against eq 11 at the formation targets with
    small numpy arrays on the same states (controls asserted equal to 1e-12), and the preset
    with its obstacles under both holds.

(f) A sweep of short runs, as a parameter study runs them: ``tvset.simulate_many`` of 100
    formations of 4 followers (each run's initial states perturbed), 50 steps each, recording
    nothing, on one thread and on all cores, against one numpy RK4 vectorized over every run's
    followers at once (the runs share their leader; final states asserted equal to 1e-9).

Each figure is the best of a few repetitions (the machine may be shared). Ratios > 1 mean tvset
is faster.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time

import numpy as np

import tvset

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "python"))
import paper_policy_reference  # noqa: E402  (the reference implementation of the test suite)

GAMMA, C0 = 0.2, 0.2
P_MAT = np.array([[1, 0, 1, 0], [0, 1, 0, 1], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)  # eq 31
A_MAT = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0], [0, 0, 0, 0]], dtype=float)
B_MAT = np.array([[0, 0], [0, 0], [1, 0], [0, 1]], dtype=float)
PS = P_MAT + P_MAT.T


def best_of(fn, repeat: int) -> float:
    """Best wall time of ``repeat`` calls of ``fn``, seconds."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


# --------------------------------------------------------------------------- eq 11, numpy
def control_rows(state, target, target_rate, ue):
    """Eq 11 for double integrators, vectorized over rows (tests/python/numpy_reference.py)."""
    e = state - target
    v = np.einsum("ni,ij,nj->n", e, P_MAT, e)
    dv = e @ PS.T
    f = state @ A_MAT.T
    rho = np.einsum("ni,ni->n", dv, f)
    sigma = dv @ B_MAT
    dv_dt = -np.einsum("ni,ni->n", dv, target_rate)
    mu = rho + GAMMA * v + dv_dt + np.einsum("ni,ni->n", sigma, ue)
    s = np.einsum("ni,ni->n", sigma, sigma)
    root = np.sqrt(mu**2 + s**2)
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = np.where(mu >= 0, (mu + root) / s, s / (root - mu))
    return np.where((s > 0)[:, None], ue - (C0 + gain)[:, None] * sigma, ue)


def control_scalar(x, p, pd, ue):
    """Eq 11 for one follower, with small numpy arrays (the "scalar per step" baseline)."""
    e = x - p
    v = e @ P_MAT @ e
    dv = PS @ e
    rho = dv @ (A_MAT @ x)
    sigma = B_MAT.T @ dv
    mu = rho + GAMMA * v - dv @ pd + sigma @ ue
    s = sigma @ sigma
    if s == 0.0:
        return ue
    root = math.sqrt(mu * mu + s * s)
    gain = (mu + root) / s if mu >= 0 else s / (root - mu)
    return ue - (C0 + gain) * sigma


# --------------------------------------------------------------------------- (a) paper preset
def paper_leader(t):
    """x_L = t, y_L = 2 sin(0.3 t): position, velocity, acceleration."""
    s, c = math.sin(0.3 * t), math.cos(0.3 * t)
    return np.array([t, 2 * s]), np.array([1.0, 0.6 * c]), np.array([0.0, -0.18 * s])


def numpy_paper_nominal(t_end=80.0, dt=0.01):
    """RK4 of the paper's two followers tracking their formation targets (no obstacles)."""
    offsets = [np.array([-5.0, 7.0]), np.array([-12.0, 0.0])]
    xs = [np.array([-20.0, -2.0, -1.0, -2.0]), np.array([-1.0, -10.0, 3.0, -2.0])]
    n = int(round(t_end / dt))
    for k in range(n):
        t = k * dt
        refs = [paper_leader(t), paper_leader(t + dt / 2), paper_leader(t + dt)]
        for i, off in enumerate(offsets):

            def f(x, r):
                pos, vel, acc = r
                p = np.concatenate([pos + off, vel])
                pd = np.concatenate([vel, acc])
                u = control_scalar(x, p, pd, acc)
                return np.array([x[2], x[3], u[0], u[1]])

            x = xs[i]
            k1 = f(x, refs[0])
            k2 = f(x + dt / 2 * k1, refs[1])
            k3 = f(x + dt / 2 * k2, refs[1])
            k4 = f(x + dt * k3, refs[2])
            xs[i] = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return xs


# --------------------------------------------------------------------------- (c) large formation
def grid(q: int, spacing: float = 4.0):
    side = math.ceil(math.sqrt(q))
    i = np.arange(q)
    r, c = i // side, i % side
    offsets = np.stack([-(5.0 + c * spacing), (r - (side - 1) / 2) * spacing], axis=1)
    rng = np.random.default_rng(5)
    x0 = np.concatenate([offsets + 0.3 * (rng.random((q, 2)) - 0.5), np.zeros((q, 2))], axis=1)
    x0[:, 2] = 1.0 + 0.2 * (rng.random(q) - 0.5)
    x0[:, 3] = 0.2 * (rng.random(q) - 0.5)
    return offsets, x0


def numpy_formation(offsets, x0, steps, dt=0.01):
    """Vectorized RK4 of a formation behind the leader p_L = (t, 0), v_L = (1, 0)."""
    x = x0.copy()
    q = len(x)
    acc = np.zeros((q, 2))

    def f(x, t):
        p = np.concatenate([offsets + np.array([t, 0.0]), np.tile([1.0, 0.0], (q, 1))], axis=1)
        pd = np.tile([1.0, 0.0, 0.0, 0.0], (q, 1))
        u = control_rows(x, p, pd, acc)
        return np.concatenate([x[:, 2:], u], axis=1)

    for k in range(steps):
        t = k * dt
        k1 = f(x, t)
        k2 = f(x + dt / 2 * k1, t + dt / 2)
        k3 = f(x + dt / 2 * k2, t + dt / 2)
        k4 = f(x + dt * k3, t + dt)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def formation_scenario(offsets, x0):
    return tvset.Scenario.from_dict(
        {
            "leader": {"path": {"kind": "line", "start": [0.0, 0.0], "velocity": [1.0, 0.0]}},
            "followers": [
                {"offset": o.tolist(), "initial_state": s.tolist()} for o, s in zip(offsets, x0)
            ],
            "controller": {"gamma": GAMMA, "c0": C0},
        }
    )


# --------------------------------------------------------------------------- (b) the controller
def bench_control(rep: int) -> None:
    n = 1_000_000
    rng = np.random.default_rng(1)
    state = rng.uniform(-20, 20, (n, 4))
    target = rng.uniform(-20, 20, (n, 4))
    ue = rng.uniform(-1, 1, (n, 2))
    rate = np.concatenate([target[:, 2:], ue], axis=1)
    ctrl = tvset.FormationController(GAMMA, C0)
    u_tv = ctrl.control(state, target, rate, ue)
    u_np = control_rows(state, target, rate, ue)
    err = np.max(np.abs(u_tv - u_np) / np.maximum(1.0, np.abs(u_np)))
    assert err < 1e-9, f"tvset and numpy disagree: {err:e}"
    # Alternate the two, so that both see the same load; keep each one's fastest.
    t_tv = t_np = math.inf
    for _ in range(rep):
        t_tv = min(t_tv, best_of(lambda: ctrl.control(state, target, rate, ue), 3))
        t_np = min(t_np, best_of(lambda: control_rows(state, target, rate, ue), 1))
    threads = os.environ.get("RAYON_NUM_THREADS")
    label = "one thread" if threads == "1" else f"{threads} threads" if threads else f"default pool, {os.cpu_count()} cores"
    row(f"(b) FormationController.control, 1,000,000 rows ({label})", 10, t_np, t_tv)
    # Non-contiguous input (every other row of a larger array) is converted once.
    wide_state = np.zeros((2 * n, 4))
    wide_state[::2] = state
    strided = wide_state[::2]
    t_st = best_of(lambda: ctrl.control(strided, target, rate, ue), rep)
    print(f"    strided state (converted once): tvset {t_st * 1e3:.1f} ms; C-contiguous: {t_tv * 1e3:.1f} ms")


# --------------------------------------------------------------------------- (d) batches
def paper_variants(k: int):
    base = tvset.Scenario.paper().to_dict()
    out = []
    for i in range(k):
        d = {**base, "followers": [dict(f) for f in base["followers"]], "controller": dict(base["controller"])}
        d["followers"][0] = {**d["followers"][0], "initial_state": list(d["followers"][0]["initial_state"])}
        d["followers"][0]["initial_state"][0] -= 0.05 * i
        d["controller"]["c0"] = 0.2 + 0.01 * i
        out.append(tvset.Scenario.from_dict(d))
    return out


def bench_many(rep: int) -> None:
    scenarios = paper_variants(64)
    opts = dict(t_end=20.0, record_every=1)
    listed = tvset.simulate_many(scenarios, **opts)
    batch = tvset.simulate_many(scenarios, stack=True, **opts)
    assert all(batch[k] == r for k, r in enumerate(listed)), "stacked and listed results differ"
    t_list = t_stack = t_hand = t_loop = t_one = math.inf
    for _ in range(rep):
        t_loop = min(t_loop, best_of(lambda: [tvset.simulate(s, **opts) for s in scenarios], 1))
        t_one = min(t_one, best_of(lambda: tvset.simulate_many(scenarios, stack=True, threads=1, **opts), 1))
        t_list = min(t_list, best_of(lambda: tvset.simulate_many(scenarios, **opts), 1))
        t_stack = min(t_stack, best_of(lambda: tvset.simulate_many(scenarios, stack=True, **opts), 1))
        t_hand = min(
            t_hand,
            best_of(lambda: np.stack([r.states for r in tvset.simulate_many(scenarios, **opts)]), 1),
        )
    print(f"(d) simulate_many, 64 paper variants, t_end = 20, every step recorded: list {t_list * 1e3:.1f} ms, "
          f"stack=True {t_stack * 1e3:.1f} ms ({t_stack / t_list:.2f}x the list), "
          f"list + numpy.stack of the states alone {t_hand * 1e3:.1f} ms; on one thread, stack=True "
          f"{t_one * 1e3:.1f} ms against a loop of simulate calls {t_loop * 1e3:.1f} ms ({t_one / t_loop:.2f}x)")


# --------------------------------------------------------------------------- (e) onboard
def zoh_states(scenario: tvset.Scenario, calls: int, hold: str, dt: float = 0.01) -> np.ndarray:
    """The measured states of a control loop closed by ``tvset.Onboard`` on exact
    zero-order-hold double integrators: (calls, q, 4), the state at each call."""
    c = tvset.Onboard(scenario, dt=dt, hold=hold)
    x = np.array(scenario.initial_states, dtype=float)
    out = np.empty((calls,) + x.shape)
    for k in range(calls):
        out[k] = x
        u = c.control(x)
        x[:, :2] += x[:, 2:] * dt + 0.5 * u * dt * dt
        x[:, 2:] += u * dt
    return out


def numpy_onboard_nominal(offsets, xs, dt: float = 0.01) -> np.ndarray:
    """Eq 11 at each follower's formation target around the paper's leader, one call per
    measured state of ``xs``: the controls, (calls, q, 2)."""
    out = np.empty(xs.shape[:2] + (2,))
    for k, x in enumerate(xs):
        pos, vel, acc = paper_leader(k * dt)
        pd = np.concatenate([vel, acc])
        for i, off in enumerate(offsets):
            out[k, i] = control_scalar(x[i], np.concatenate([pos + off, vel]), pd, acc)
    return out


def tvset_onboard(scenario: tvset.Scenario, xs: np.ndarray, hold: str) -> np.ndarray:
    """``tvset.Onboard.control`` fed the measured states ``xs``, one call each."""
    c = tvset.Onboard(scenario, hold=hold)
    out = np.empty(xs.shape[:2] + (2,))
    for k, x in enumerate(xs):
        out[k] = c.control(x)
    return out


def bench_onboard(rep: int, formation: tvset.Scenario, paper: tvset.Scenario) -> None:
    calls = 8000
    offsets = list(paper.offsets)
    xs = zoh_states(formation, calls, "sample")
    u_np = numpy_onboard_nominal(offsets, xs)
    assert np.allclose(u_np, tvset_onboard(formation, xs, "sample"), rtol=1e-12, atol=1e-12), "controls disagree"
    t_np = best_of(lambda: numpy_onboard_nominal(offsets, xs), 1)
    t_tv = best_of(lambda: tvset_onboard(formation, xs, "sample"), rep)
    row("(e) Onboard.control, 8,000 calls, no obstacles, same work", 1, t_np, t_tv, target_text="—")
    for hold in ("sample", "mean"):
        xp = zoh_states(paper, calls, hold)
        t = best_of(lambda: tvset_onboard(paper, xp, hold), rep)
        print(f"    the paper preset, guarded supervisor, hold={hold!r}: {t / calls * 1e6:.2f} us per call from Python")


# --------------------------------------------------------------------------- main
def bench_sweep(rep: int, runs: int = 100, q: int = 4, steps: int = 50) -> None:
    """(f) A sweep of short runs: ``runs`` formations of ``q`` followers (``grid(q)``, each run's
    initial states perturbed), ``steps`` steps each, recording nothing."""
    offsets, x0 = grid(q)
    rng = np.random.default_rng(11)
    starts = [x0 + 0.2 * (rng.random(x0.shape) - 0.5) for _ in range(runs)]
    scenarios = [formation_scenario(offsets, x) for x in starts]
    t_end = steps * 0.01
    # numpy: one RK4 over every run's followers at once (the runs share the leader).
    all_offsets, all_x0 = np.concatenate([offsets] * runs), np.concatenate(starts)
    x_np = numpy_formation(all_offsets, all_x0, steps)
    results = tvset.simulate_many(scenarios, t_end=t_end, dt=0.01, record_every=steps)
    x_tv = np.concatenate([np.asarray(r.states)[-1] for r in results])
    assert np.max(np.abs(x_tv - x_np)) < 1e-9, "tvset and numpy sweeps disagree"
    t_np = best_of(lambda: numpy_formation(all_offsets, all_x0, steps), rep)
    for threads in (1, None):
        t_tv = best_of(
            lambda: tvset.simulate_many(scenarios, t_end=t_end, dt=0.01, record_every=0, threads=threads), rep * 4
        )
        label = "one thread" if threads == 1 else "all cores"
        row(f"(f) sweep, {runs} runs of {q} followers x {steps} steps, {label}", 1, t_np, t_tv, target_text="—")
        print(f"    tvset {t_tv / runs * 1e6:.1f} us a run (numpy: every run's followers in one array)")


def row(name, target, numpy_s, tvset_s, unit="s", base="numpy", target_text=None):
    ratio = numpy_s / tvset_s
    ok = "meets" if ratio >= target else "MISSES"
    goal = f"target >= {target}x: {ok}" if target_text is None else f"target {target_text}"
    print(f"{name:<58} {base} {numpy_s:10.4g} {unit}  tvset {tvset_s:10.4g} {unit}  "
          f"ratio {ratio:8.1f}x  ({goal})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, shorter (c)")
    ap.add_argument("--only-b", action="store_true", help="only (b) (run with RAYON_NUM_THREADS=1 for one thread)")
    args = ap.parse_args()
    rep = 2 if args.quick else 5
    print(f"tvset {tvset.__version__}, vector loop on {tvset.instruction_set()} (TVSET_SIMD narrows it)")
    if args.only_b:
        bench_control(rep)
        return

    # (a)
    paper = tvset.Scenario.paper()
    d = paper.to_dict()
    d["obstacles"] = []
    formation = tvset.Scenario.from_dict(d)
    # (a1) the paper policy, the same work in plain Python (results identical bit for bit)
    literal = tvset.simulate(paper, t_end=80.0, dt=0.01, policy="paper", record_every=1)
    ref = paper_policy_reference.simulate_paper_policy(paper.to_dict(), t_end=80.0, dt=0.01)
    assert paper_policy_reference.first_difference(ref, literal) is None, "tvset and the reference disagree"
    t_tv = best_of(lambda: tvset.simulate(paper, t_end=80.0, dt=0.01, policy="paper", record_every=1), rep * 4)
    t_py = best_of(lambda: paper_policy_reference.simulate_paper_policy(paper.to_dict(), t_end=80.0, dt=0.01), 1)
    row("(a1) paper preset, policy paper, same work", 1000, t_py, t_tv, base="Python")
    # (a2) the formation alone, the same work in numpy (final states identical bit for bit)
    x_np = np.array(numpy_paper_nominal())
    x_tv = np.asarray(tvset.simulate(formation, t_end=80.0, dt=0.01, record_every=1).states)[-1]
    assert np.array_equal(x_np, x_tv), "tvset and numpy formations disagree"
    t_tv = best_of(lambda: tvset.simulate(formation, t_end=80.0, dt=0.01, record_every=1), rep * 4)
    t_np = best_of(numpy_paper_nominal, 1)
    row("(a2) paper formation, no obstacles, same work (numpy)", 1000, t_np, t_tv)
    x_tv0 = np.asarray(tvset.simulate(formation, t_end=80.0, dt=0.01, record_every=8000).states)[-1]
    assert np.array_equal(x_np, x_tv0), "tvset recording the last step and numpy disagree"
    t_tv0 = best_of(lambda: tvset.simulate(formation, t_end=80.0, dt=0.01, record_every=8000), rep * 4)
    row("     the same, tvset recording the first and last steps only", 1000, t_np, t_tv0)
    # (a3) the default supervisor against the nominal numpy baseline
    t_tv = best_of(lambda: tvset.simulate(paper, t_end=80.0, dt=0.01, record_every=1), rep * 4)
    row("(a3) paper preset, guarded (numpy: nominal only, less work)", 1000, t_np, t_tv)

    # (b), with the default pool here and on one thread in a subprocess
    bench_control(rep)
    if os.environ.get("RAYON_NUM_THREADS") is None:
        env = dict(os.environ, RAYON_NUM_THREADS="1")
        cmd = [sys.executable, os.path.abspath(__file__), "--only-b"] + (["--quick"] if args.quick else [])
        subprocess.run(cmd, env=env, check=True)

    # (c)
    q = 100_000
    steps = 20 if args.quick else 50
    offsets, x0 = grid(q)
    scenario = formation_scenario(offsets, x0)
    t_end = steps * 0.01
    x_np = numpy_formation(offsets, x0, 2)
    r = tvset.simulate(scenario, t_end=0.02, dt=0.01, record_every=1)
    states = np.asarray(r.states)[-1].reshape(q, 4)
    assert np.max(np.abs(states - x_np)) < 1e-9, "tvset and numpy formations disagree"
    t_np = best_of(lambda: numpy_formation(offsets, x0, steps), max(1, rep // 2))
    for parallel in (False, True):
        t_tv = best_of(
            lambda: tvset.simulate(scenario, t_end=t_end, dt=0.01, record_every=0, parallel=parallel),
            max(1, rep // 2),
        )
        label = "parallel" if parallel else "sequential"
        row(f"(c) q = 100,000, {steps} steps, no obstacles, tvset {label}", 20, t_np, t_tv)
        print(f"    tvset {label}: {q * steps / t_tv / 1e6:.1f} M follower-steps/s; "
              f"numpy: {q * steps / t_np / 1e6:.2f} M follower-steps/s")

    # (d)
    bench_many(rep)

    # (e)
    bench_onboard(rep, formation, paper)

    # (f)
    bench_sweep(rep)


if __name__ == "__main__":
    main()
