#!/usr/bin/env python3
"""An independent scalar implementation of ``tvset.simulate(...)`` under the default
**guarded** policy (``policy="guarded"``).

    python tests/python/guarded_policy_reference.py           # one timed run of the paper preset
    python tests/python/guarded_policy_reference.py --check   # and compare it with tvset

``simulate_guarded_policy(scenario, t_end, dt)`` runs a scenario in tvset's dict form under the
guarded avoidance rules, whatever the dict's ``avoidance.policy`` says. It is the companion of
``paper_policy_reference.py`` (whose leader paths, ellipses, limit cycles, quintics, eq 11
controller, cubic-Hermite level minimum and comparison helpers it imports unchanged) and, like
it, plain Python: one vehicle at a time, one step at a time, Python floats.

What it adds (crates/tvset-core/src/supervisor.rs, module docs **Guarded**, and sim.rs):

* detection: inside the safety region ``l < k`` at the step's end or on the step's cubic
  interpolant, or (the early rule) at ``p + v dt + a dt²/2`` below ``k/2``; approaching
  (``∇l·v < 0``) and on its way (the velocity ray, or the parabola over 3 s in 12 chords);
  the latch on the obstacle just left (re-detected only when the ray meets it within
  ``emergency_time``); up to four detected obstacles, most urgent first;
* the transition in (``plan_in``): quintics of ``T_in``, ``T_in/2``, … (down to two steps)
  onto the cycle solution through the vehicle's position, checked step by step against every
  obstacle (``plan_min_level``), the cycle solution's approach after it checked unless it
  ``settles_alone``, rejected when RK4 breaks the level identity (``keeps_level_identity``);
* the candidates' order (``auto`` obstacles on their preferred side first, then the other; a
  transition out's own obstacle last, on its side), the returns (``MAX_RETURNS``, the reversed
  fixed obstacles tried before going back a second time), waiting (``can_wait``), emergency
  reversal, the fallbacks when nothing can be planned;
* the guarded exit (every ``future_stride`` steps on the cycle): line of sight to the virtual
  reference (beyond ``1e-6``), its future over the look-ahead horizon past the ellipse, then
  blends of ``T_out``, ``2T_out``, ``3T_out``, ``T_out/2`` (within the horizon), clear of the
  obstacle and of the others until their safety regions, at least ``T_in`` before the first,
  calm (peak speed), with a gentle handover (``gentle_handover``), the hold rule after the
  returns are used up, the calm-only rule past ``max_revolutions``;
* the blend reference (``blend``) integrated with the cycle solution it leaves;
* ``"auto"`` directions: ``detour_cost`` / ``preferred_side``, the side kept per encounter
  (``side_for``), the ``Ahead`` future of a handover;
* the simulator's drive: the leader planned ``horizon`` steps ahead of the followers (its
  virtual future is its path, ``PathFuture``), the followers' virtual futures read from the
  leader's planned references (``FormationFuture``), ``prev`` the kinematics (position,
  velocity, the step's first-stage control) at the start of the last step.

tvset's broad phase (a grid over the safety regions' bounding discs) is replaced, as in the
paper reference, by the same disc test over every obstacle in index order, which visits the
same obstacles in the same order. The order of the floating-point operations follows the
Rust source operation by operation.
"""

from __future__ import annotations

import math
import os
import sys


sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import paper_policy_reference as ppr  # noqa: E402
from paper_policy_reference import (  # noqa: E402
    NOMINAL,
    ON_CYCLE,
    TRANSITION_IN,
    TRANSITION_OUT,
    Ellipse,
    LimitCycle,
    Quintic,
    hermite_min_level,
    _reference_ok,
    read_run,
    round_half_away,
    run_followers,
)

_AVOIDANCE_DEFAULTS = {"safety_level": 1.0, "transition_in": 1.0, "transition_out": 2.0,
                       "max_revolutions": 2.0, "lookahead": 6.0, "emergency_time": 1.0}

PLAN_TOLERANCE = 1e-7  # supervisor.rs
MAX_RETURNS = 2
MAX_PLAN_STEPS = 1_000_000
INF = math.inf
TAU = math.tau


def fmin(a, b):
    """Rust's ``f64::min`` (a NaN argument gives the other)."""
    if a != a:
        return b
    return b if b < a else a


def fmax(a, b):
    """Rust's ``f64::max``."""
    if a != a:
        return b
    return b if b > a else a


def norm2(x, y):
    return math.sqrt(x * x + y * y)


def isfinite(*vs):
    return all(math.isfinite(v) for v in vs)


# --------------------------------------------------------------------------- obstacles
class Obstacle:
    """An ellipse with its cycle as given and reversed (obstacle.rs `Obstacle`)."""

    def __init__(self, e, omega, auto):
        self.e = e
        self.cycle = LimitCycle(e, omega)
        self.reverse = LimitCycle(e, -omega)
        self.auto = auto
        for c in (self.cycle, self.reverse):
            h = c.h
            # nalgebra's Frobenius norm: column by column, (h00² + h10²) + (h01² + h11²)
            c.h_norm = math.sqrt((h[0] * h[0] + h[2] * h[2]) + (h[1] * h[1] + h[3] * h[3]))
            c.period = TAU / abs(c.omega)

    def cycle_of(self, reversed_):
        return self.reverse if reversed_ else self.cycle


def parse_obstacle(spec):
    """scenario.rs `ObstacleSpec::obstacle`: a signed omega, a magnitude with a direction, or a
    speed (without a direction: auto)."""
    e = Ellipse(spec["center"][0], spec["center"][1], spec["a"], spec["b"], float(spec.get("phi") or 0.0))
    omega, speed, direction = spec.get("omega"), spec.get("speed"), spec.get("direction")
    if omega is not None and speed is not None:
        raise ValueError("an obstacle takes either omega or speed, not both")
    if omega is None and speed is None:
        raise ValueError("an obstacle needs omega or speed")
    if speed is not None:
        if not (speed > 0.0 and math.isfinite(speed)):
            raise ValueError(f"speed must be > 0 (got {speed})")
        rate = math.tau * speed / e.perimeter()
    else:
        rate = float(omega)
    if direction is None:
        if speed is None:
            return Obstacle(e, rate, False)
        direction = "auto"
    if not (rate > 0.0 and math.isfinite(rate)):
        raise ValueError(f"with a direction, omega must be a magnitude > 0 (got {rate})")
    if direction == "ccw":
        return Obstacle(e, rate, False)
    if direction == "cw":
        return Obstacle(e, -rate, False)
    if direction == "auto":
        return Obstacle(e, rate, True)
    raise ValueError(f"unknown direction {direction!r}")


class Field:
    """The shared obstacle field; the broad phase as the plain disc test in index order."""

    def __init__(self, obstacles, k):
        self.obs = obstacles
        s = math.sqrt(1.0 + k)
        self.reach = [max(o.e.a, o.e.b) * s * (1.0 + 1e-9) for o in obstacles]
        self.centers = [(o.e.xc, o.e.yc) for o in obstacles]

    def near(self, x, y, extra):
        out = []
        for j, (cx, cy) in enumerate(self.centers):
            r = self.reach[j] + extra
            dx, dy = x - cx, y - cy
            if dx * dx + dy * dy <= r * r:
                out.append(j)
        return out

    def any_other_near(self, x, y, extra, j):
        for k, (cx, cy) in enumerate(self.centers):
            if k == j:
                continue
            r = self.reach[k] + extra
            dx, dy = x - cx, y - cy
            if dx * dx + dy * dy <= r * r:
                return True
        return False


# --------------------------------------------------------------------------- geometry helpers
def ray_entry_time(e, p, v):
    iv = e.line_interior_interval(p, (p[0] + v[0], p[1] + v[1]))
    if iv is None:
        return None
    lo, hi = iv
    return (lo if lo > 0.0 else 0.0) if hi > 0.0 else None


def blocks_line_of_sight(e, p0, p1):
    u0, u1 = e.to_unit(*p0), e.to_unit(*p1)
    ln = norm2(u1[0] - u0[0], u1[1] - u0[1])
    iv = e.line_interior_interval(p0, p1)
    if iv is not None:
        lo, hi = iv
        return (fmin(hi, 1.0) - fmax(lo, 0.0)) * ln > 1e-6
    return ln == 0.0 and e.level(*p0) < -1e-6


def on_its_way(e, now):
    if ray_entry_time(e, (now[0], now[1]), (now[2], now[3])) is not None:
        return True
    prev = (now[0], now[1])
    for k in range(1, 13):
        tau = 3.0 * k / 12.0
        hh = 0.5 * tau * tau
        p = (now[0] + now[2] * tau + now[4] * hh, now[1] + now[3] * tau + now[5] * hh)
        if e.segment_hits_interior(prev, p):
            return True
        prev = p
    return False


def plan_min_level(field, dt, n, sample):
    prev = sample(0)
    m = INF
    obs = field.obs
    for i in range(1, n + 1):
        cur = sample(i)
        ln = norm2(cur[0] - prev[0], cur[1] - prev[1])
        for j in field.near(prev[0], prev[1], ln):
            h = hermite_min_level(obs[j].e, prev, cur, dt)
            if h < m:
                m = h
        prev = cur
    return m


def settles_alone(field, j, cycle, z, dt):
    e = cycle.e
    l = e.level(*z)
    if not math.isfinite(l):
        return False
    radius = max(e.a, e.b) * math.sqrt(1.0 + fmax(l, 0.0)) * (1.0 + 1e-6)
    step = 2.0 * dt * (cycle.h_norm + abs(l) + 1.0) * radius
    return not field.any_other_near(e.xc, e.yc, radius + 2.0 * step, j)


def keeps_level_identity(e, l0, z):
    l = e.level(*z)
    return l <= fmax(l0, 0.0) + 1e-3 * (1.0 + abs(l0))


def integrate_cycle(cycle, z, dt, n):
    for _ in range(n):
        z = cycle.rk4_step(z[0], z[1], dt)
    return z


def make_quintic(t0, t1, start, end):
    """``Quintic::new(...).ok()``."""
    if not (isfinite(t0, t1) and isfinite(*start) and isfinite(*end)):
        return None
    try:
        return Quintic(t0, t1, start, end)
    except FloatingPointError:
        return None


def blend(c, p, tau, duration):
    """supervisor.rs `blend`: r = c + s(τ)(p − c) with the smoothstep s."""
    if tau < 0.0:
        tau = 0.0
    if tau > 1.0:
        tau = 1.0
    t2 = tau * tau
    s = t2 * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
    ds = 30.0 * t2 * (1.0 - tau) * (1.0 - tau) / duration
    dds = 60.0 * tau * (1.0 + tau * (-3.0 + 2.0 * tau)) / (duration * duration)
    dx, dy = p[0] - c[0], p[1] - c[1]
    dvx, dvy = p[2] - c[2], p[3] - c[3]
    dax, day = p[4] - c[4], p[5] - c[5]
    ds2 = 2.0 * ds
    return (c[0] + s * dx, c[1] + s * dy,
            c[2] + ds * dx + s * dvx, c[3] + ds * dy + s * dvy,
            c[4] + dds * dx + ds2 * dvx + s * dax, c[5] + dds * dy + ds2 * dvy + s * day)


# --------------------------------------------------------------------------- parameters, futures
class Params:
    """supervisor.rs `SupervisorParams` (and the configuration)."""

    def __init__(self, av, dt):
        g = lambda key: float(_AVOIDANCE_DEFAULTS[key] if av.get(key) is None else av[key])  # noqa: E731
        self.k = g("safety_level")
        self.t_in, self.t_out = g("transition_in"), g("transition_out")
        self.max_revolutions = g("max_revolutions")
        self.lookahead, self.emergency_time = g("lookahead"), g("emergency_time")
        for name, v in (("safety_level", self.k), ("transition_in", self.t_in), ("transition_out", self.t_out),
                        ("max_revolutions", self.max_revolutions), ("lookahead", self.lookahead)):
            if not (v > 0.0 and math.isfinite(v)):
                raise ValueError(f"avoidance.{name} must be > 0 (got {v})")
        if not (self.emergency_time >= 0.0 and math.isfinite(self.emergency_time)):
            raise ValueError(f"avoidance.emergency_time must be >= 0 (got {self.emergency_time})")
        if self.lookahead < self.t_out:
            raise ValueError("avoidance.lookahead must be >= avoidance.transition_out")
        self.dt = dt

        def steps(t):
            n = round_half_away(t / dt)
            if n > MAX_PLAN_STEPS:
                raise ValueError(f"a duration of {t} is more than {MAX_PLAN_STEPS} steps")
            return max(n, 1)

        horizon = steps(self.lookahead)
        self.out_steps = steps(self.t_out)
        self.in_steps = steps(self.t_in)
        self.horizon_steps = max(horizon, self.out_steps)
        self.future_stride = steps(0.05)
        self.settle_steps = math.ceil((0.5 * math.log(1.0 + self.k) + 3.5) / dt)


class PathFuture:
    """The leader's nominal path as its virtual future (sim.rs `PathFuture`)."""

    def __init__(self, path, t, dt):
        self.path, self.t, self.dt = path, t, dt

    def at_step(self, k):
        return self.path.sample(self.t + k * self.dt)


class FormationFuture:
    """A follower's formation target read from the leader's planned references."""

    def __init__(self, plan, base, ox, oy):
        self.plan, self.base, self.ox, self.oy = plan, base, ox, oy

    def at_step(self, k):
        s = self.plan[self.base + k][0][0]
        return (s[0] + self.ox, s[1] + self.oy, s[2], s[3], s[4], s[5])


class Ahead:
    """A virtual future seen ``ahead`` steps later, extrapolated past the horizon."""

    def __init__(self, virt, ahead, horizon, dt):
        self.virt, self.ahead, self.horizon, self.dt = virt, ahead, horizon, dt

    def at_step(self, k):
        k = self.ahead + k
        if k <= self.horizon:
            return self.virt.at_step(k)
        last = self.virt.at_step(self.horizon)
        s = (k - self.horizon) * self.dt
        return (last[0] + last[2] * s, last[1] + last[3] * s, last[2], last[3], 0.0, 0.0)


def detour_cost(P, cycle, p, virt):
    e = cycle.e
    stride = P.future_stride
    dt = P.dt
    h = stride * dt
    horizon = P.horizon_steps
    last = virt.at_step(horizon)
    lookahead = P.lookahead
    max_k = math.ceil((2.0 * cycle.period + lookahead) / dt)
    z = p
    cost = 0.0
    k = 0
    while True:
        if k <= horizon:
            v = virt.at_step(k)
            vx, vy, wx, wy = v[0], v[1], v[2], v[3]
        else:
            s = (k - horizon) * dt
            vx, vy, wx, wy = last[0] + last[2] * s, last[1] + last[3] * s, last[2], last[3]
        gap = norm2(z[0] - vx, z[1] - vy)
        l = e.level(*z)
        if l < 0.0:
            r = math.sqrt(1.0 + l)
            zc = (e.xc + (z[0] - e.xc) / r, e.yc + (z[1] - e.yc) / r)
        else:
            zc = z
        clear = (not e.level(vx, vy) < 0.0
                 and not blocks_line_of_sight(e, zc, (vx, vy))
                 and not e.segment_hits_interior((vx, vy), (vx + wx * lookahead, vy + wy * lookahead)))
        if clear or k >= max_k or not math.isfinite(gap):
            return cost + 0.5 * P.t_out * gap
        cost += gap * h
        z = cycle.rk4_step(z[0], z[1], h)
        k += stride


def preferred_side(P, obstacle, p, virt):
    ccw = detour_cost(P, obstacle.cycle_of(False), p, virt)
    cw = detour_cost(P, obstacle.cycle_of(True), p, virt)
    return not (math.isfinite(ccw) and math.isfinite(cw)) or ccw <= cw * (1.0 + 1e-9)


class InPlan:
    __slots__ = ("clear", "quintic", "z_end", "steps", "reversed")

    def __init__(self, clear, quintic, z_end, steps, reversed_):
        self.clear, self.quintic, self.z_end, self.steps, self.reversed = clear, quintic, z_end, steps, reversed_


# --------------------------------------------------------------------------- the guarded supervisor
class GuardedSupervisor:
    """supervisor.rs `Supervisor` under `Policy::Guarded` (leader and followers alike)."""

    def __init__(self):
        self.kind = NOMINAL
        self.obstacle = -1
        self.quintic = None
        self.end_step = 0
        self.z = (0.0, 0.0)
        self.angle = 0.0
        self.last_angle = 0.0
        self.blocked = False
        self.last_cleared = None
        self.switches = 0
        self.blend_t0 = 0.0
        self.blend_duration = 1.0
        self.verified_until = 0
        self.reversed = False
        self.returns = 0

    def mode_obstacle(self):
        return -1 if self.kind == NOMINAL else self.obstacle

    def is_quiescent(self):
        return self.kind == NOMINAL and self.last_cleared is None

    def is_blend(self):
        return self.kind == TRANSITION_OUT and self.quintic is None

    def start_cycle(self, field):
        u = field.obs[self.obstacle].e.to_unit(*self.z)
        self.last_angle = math.atan2(u[1], u[0])

    def past_max_revolutions(self, P):
        return abs(self.angle) >= TAU * P.max_revolutions

    # ---- the reference
    def kinematics_now(self, field, t, nominal_now):
        """sim.rs `Leader::kinematics_now`."""
        if self.kind == NOMINAL or (self.kind == TRANSITION_IN and self.quintic is None):
            return nominal_now()
        if self.quintic is not None:
            return self.quintic.eval(t)
        c = field.obs[self.obstacle].cycle_of(self.reversed).kinematics(*self.z)
        if self.kind == ON_CYCLE:
            return c
        return blend(c, nominal_now(), (t - self.blend_t0) / self.blend_duration, self.blend_duration)

    def reference_stages(self, field, t, dt, nominal):
        """sim.rs `reference_stages`: the reference at t, t+dt/2, t+dt/2, t+dt, and the cycle
        state after the step (or None)."""
        h2 = 0.5 * dt
        if self.kind == NOMINAL or (self.kind == TRANSITION_IN and self.quintic is None):
            return [nominal(0), nominal(1), nominal(2), nominal(3)], None
        if self.quintic is not None:
            q = self.quintic
            mid = q.eval(t + h2)
            return [q.eval(t), mid, mid, q.eval(t + dt)], None
        cycle = field.obs[self.obstacle].cycle_of(self.reversed)
        z = self.z
        c1 = cycle.kinematics(*z)
        c2 = cycle.kinematics(z[0] + h2 * c1[2], z[1] + h2 * c1[3])
        c3 = cycle.kinematics(z[0] + h2 * c2[2], z[1] + h2 * c2[3])
        c4 = cycle.kinematics(z[0] + dt * c3[2], z[1] + dt * c3[3])
        c6 = dt / 6.0
        z_next = (z[0] + c6 * (c1[2] + 2.0 * c2[2] + 2.0 * c3[2] + c4[2]),
                  z[1] + c6 * (c1[3] + 2.0 * c2[3] + 2.0 * c3[3] + c4[3]))
        stages = [c1, c2, c3, c4]
        if self.kind == TRANSITION_OUT:
            times = (t, t + h2, t + h2, t + dt)
            t0, d = self.blend_t0, self.blend_duration
            stages = [blend(stages[k], nominal(k), (times[k] - t0) / d, d) for k in range(4)]
        return stages, z_next

    # ---- the switching rules
    def supervise(self, P, field, step, t, now, prev, virt, emit):
        obs = field.obs
        # 1. Transitions that end now.
        if self.kind == TRANSITION_IN and step >= self.end_step:
            self.kind, self.quintic = ON_CYCLE, None
            self.start_cycle(field)
            self.switches += 1
            emit("reached_cycle", self.obstacle)
        elif self.kind == TRANSITION_OUT and step >= self.end_step:
            self.kind, self.quintic = NOMINAL, None
            self.switches += 1
            emit("rejoined", self.obstacle)
        # The latch on the last cleared obstacle.
        if self.last_cleared is not None:
            if obs[self.last_cleared].e.level(now[0], now[1]) >= P.k:
                self.last_cleared = None
        # 2. On the cycle: liveness, then the exit test.
        if self.kind == ON_CYCLE:
            j = self.obstacle
            u = obs[j].e.to_unit(*self.z)
            a = math.atan2(u[1], u[0])
            d = a - self.last_angle
            if d > math.pi:
                d -= TAU
            elif d < -math.pi:
                d += TAU
            self.angle += abs(d)
            self.last_angle = a
            if not self.blocked and self.past_max_revolutions(P):
                self.blocked = True
                emit("blocked", j)
            if step % P.future_stride != 0:
                return
            plan = self.guarded_exit(P, field, t, now, virt)
            if plan is not None:
                n, verified = plan
                self.switches += 1
                self.last_cleared = j
                emit("leaving", j)
                self.kind, self.quintic = TRANSITION_OUT, None
                self.blend_t0 = t
                self.blend_duration = n * P.dt
                self.end_step = step + n
                self.verified_until = step + verified
            return
        # 3. Detection.
        if self.kind not in (NOMINAL, TRANSITION_OUT):
            return
        current = self.obstacle if self.kind == TRANSITION_OUT else None
        k = P.k
        dt = P.dt
        step_len = 0.0 if prev is None else norm2(now[0] - prev[0], now[1] - prev[1])
        found = [(-1, INF)] * 4
        for j in field.near(now[0], now[1], step_len):
            if j == current:
                continue
            e = obs[j].e
            l = hermite_min_level(e, prev, now, dt) if prev is not None else e.level(now[0], now[1])
            if l >= k:
                hh = 0.5 * dt * dt
                ln = e.level(now[0] + now[2] * dt + now[4] * hh, now[1] + now[3] * dt + now[5] * hh)
                if ln != ln or ln >= 0.5 * k:
                    continue
                l = ln
            if self.last_cleared == j:
                entry = ray_entry_time(e, (now[0], now[1]), (now[2], now[3]))
                if entry is None or not entry <= P.emergency_time:
                    continue
            else:
                g = e.gradient(now[0], now[1])
                if g[0] * now[2] + g[1] * now[3] >= 0.0 or not on_its_way(e, now):
                    continue
            if l < found[3][1]:
                i = 3
                while i > 0 and l < found[i - 1][1]:
                    found[i] = found[i - 1]
                    i -= 1
                found[i] = (j, l)
        detected = [c[0] for c in found if c[0] != -1]  # (the slots fill from the front)
        if not detected:
            return
        pos = (now[0], now[1])
        best = [None]  # (j, InPlan)
        back = (current, self.reversed) if current is not None else None
        returned = current is not None and self.returns > 0

        def candidates():
            for j in detected:
                o = obs[j]
                first = o.auto and self.side_for(P, step, field, j, pos, virt)
                yield j, first
                if o.auto:
                    yield j, not first
            if back is not None and not returned:
                yield back

        def try_plan(j, reversed_):
            plan = self.plan_in(P, field, t, now, j, reversed_)
            if plan is None:
                return False
            clear = plan.clear >= -PLAN_TOLERANCE
            if best[0] is None or plan.clear > best[0][1].clear:
                best[0] = (j, plan)
            return clear

        for j, r in candidates():
            if try_plan(j, r):
                break
        settled = best[0] is not None and best[0][1].clear >= -PLAN_TOLERANCE
        if returned and not settled:
            reversed_clear = any(not obs[j].auto and try_plan(j, True) for j in detected)
            if not reversed_clear and back is not None:
                try_plan(*back)
        if self.kind == TRANSITION_OUT:
            can_wait = step < self.verified_until
        else:
            lim = fmax(0.25, 4.0 * dt)
            can_wait = True
            for j in detected:
                te = ray_entry_time(obs[j].e, pos, (now[2], now[3]))
                if not (te is None or te > lim):
                    can_wait = False
                    break
        unclear = best[0] is not None and best[0][1].clear < -PLAN_TOLERANCE
        if not returned and unclear and not can_wait:
            for j in detected:
                if not obs[j].auto and try_plan(j, True):
                    break
        b = best[0]
        if b is not None and b[1].clear < -PLAN_TOLERANCE and can_wait:
            return
        if b is not None:
            j, plan = b
            self.begin_encounter(j)
            self.obstacle = j
            self.reversed = plan.reversed
            self.switches += 1
            self.kind = TRANSITION_IN
            self.quintic = plan.quintic
            self.z = plan.z_end
            self.end_step = step + plan.steps
        elif obs[detected[0]].e.level(now[0], now[1]) >= k:
            return
        else:
            j = detected[0]
            reversed_ = obs[j].auto and self.side_for(P, step, field, j, pos, virt)
            self.begin_encounter(j)
            self.obstacle = j
            self.reversed = reversed_
            self.switches += 1
            self.kind, self.quintic = ON_CYCLE, None
            self.z = pos
            self.start_cycle(field)
        emit("detected", self.obstacle)
        if self.kind == ON_CYCLE:
            emit("reached_cycle", self.obstacle)

    def side_for(self, P, step, field, j, p, virt):
        recent = self.kind != NOMINAL or step <= self.end_step + P.horizon_steps
        if self.obstacle == j and recent:
            return self.reversed
        return not preferred_side(P, field.obs[j], p, virt)

    def is_return(self, j):
        return j == self.obstacle and (self.kind == TRANSITION_OUT or self.last_cleared == j)

    def begin_encounter(self, j):
        if self.is_return(j):
            self.returns = min(self.returns + 1, 255)
        else:
            self.returns = 0
            self.angle = 0.0

    def plan_in(self, P, field, t, now, j, reversed_):
        cycle = field.obs[j].cycle_of(reversed_)
        e = cycle.e
        dt = P.dt
        n = P.in_steps
        best = None
        pos = (now[0], now[1])
        l_start = e.level(*pos)
        while True:
            z_end = integrate_cycle(cycle, pos, dt, n)
            q = None
            if keeps_level_identity(e, l_start, z_end):
                q = make_quintic(t, t + n * dt, now, cycle.kinematics(*z_end))
            if q is not None:
                clear = plan_min_level(field, dt, n, lambda i, q=q: q.eval(t + i * dt))
                if clear >= -PLAN_TOLERANCE and not settles_alone(field, j, cycle, z_end, dt):
                    state = [z_end, 0]

                    def settle(i, state=state):
                        z, last = state
                        while last < i:
                            z = cycle.rk4_step(z[0], z[1], dt)
                            last += 1
                        state[0], state[1] = z, last
                        return cycle.kinematics(*z)

                    clear = fmin(clear, plan_min_level(field, dt, P.settle_steps, settle))
                if best is None or clear > best.clear:
                    best = InPlan(clear, q, z_end, n, reversed_)
                if clear >= -PLAN_TOLERANCE:
                    break
            if n <= 2:
                break
            n = max(n // 2, 2)
        return best

    def gentle_handover(self, P, field, t, at, m, ahead, virt):
        o = field.obs[m]
        reversed_ = o.auto and not preferred_side(P, o, (at[0], at[1]), Ahead(virt, ahead, P.horizon_steps, P.dt))
        p = self.plan_in(P, field, t, at, m, reversed_)
        return p is not None and p.clear >= -PLAN_TOLERANCE and 2 * p.steps >= P.in_steps

    def guarded_exit(self, P, field, t, now, virt):
        """(n, verified) of the blend to take, or None."""
        obs = field.obs
        e = obs[self.obstacle].e
        v0 = virt.at_step(0)
        if e.level(v0[0], v0[1]) < 0.0 or blocks_line_of_sight(e, (now[0], now[1]), (v0[0], v0[1])):
            return None
        stride = P.future_stride
        prev = (v0[0], v0[1])
        k = stride
        while k <= P.horizon_steps:
            v = virt.at_step(k)
            p = (v[0], v[1])
            if e.segment_hits_interior(prev, p):
                return None
            prev = p
            k += stride
        cycle = obs[self.obstacle].cycle_of(self.reversed)
        dt = P.dt
        out = P.out_steps
        j = self.obstacle
        hold = self.returns >= MAX_RETURNS
        over = self.past_max_revolutions(P)
        slowest = None  # (peak, gentle, n, verified)
        first_calm = None
        ks = P.k
        for n in (out, 2 * out, 3 * out, max(out // 2, 1)):
            if n > P.horizon_steps:
                continue
            duration = n * dt
            st = [self.z, 0.0]  # z, peak

            def sample(i, st=st, n=n, duration=duration):
                z = st[0]
                if i > 0:
                    z = cycle.rk4_step(z[0], z[1], dt)
                    st[0] = z
                r = blend(cycle.kinematics(*z), virt.at_step(i), i / n, duration)
                st[1] = fmax(st[1], norm2(r[2], r[3]))
                return r

            prev = sample(0)
            clear = INF
            verified = n
            handover = None
            chord_peak = 0.0  # each step's chord speed: a lower bound of the blend's speed there
            for i in range(1, n + 1):
                cur = sample(i)
                ln = norm2(cur[0] - prev[0], cur[1] - prev[1])
                chord_peak = fmax(chord_peak, ln / dt)
                others = verified == n
                entered = None
                for m in field.near(prev[0], prev[1], ln):
                    if m == j or others:
                        l = hermite_min_level(obs[m].e, prev, cur, dt)
                        clear = fmin(clear, l)
                        if m != j and l < ks and (entered is None or l < entered[1]):
                            entered = (m, l)
                if others and entered is not None:
                    verified = i
                    handover = (entered[0], cur)
                prev = cur
            peak = fmax(st[1], chord_peak)
            if clear < -PLAN_TOLERANCE or verified < min(n, P.in_steps) or (hold and verified < n):
                continue
            vn = virt.at_step(n)
            calm = 2.0 * fmax(norm2(now[2], now[3]), norm2(vn[2], vn[3])) + 1.0
            if over and peak > calm:
                continue
            gentle = handover is None or self.gentle_handover(P, field, t + verified * dt, handover[1], handover[0],
                                                              verified, virt)
            if peak <= calm and gentle:
                return n, verified
            if slowest is None or (not gentle, peak) < (not slowest[1], slowest[0]):
                slowest = (peak, gentle, n, verified)
            if peak <= calm and first_calm is None:
                first_calm = (n, verified)
        if slowest is not None and slowest[1]:
            return slowest[2], slowest[3]
        if first_calm is not None:
            return first_calm
        if slowest is not None:
            return slowest[2], slowest[3]
        return None


# --------------------------------------------------------------------------- the simulation
def _plan_leader(path, P, field, n_plan):
    """The leader's reference at steps 0..n_plan-1: (stages, events, mode, obstacle) per step.
    tvset plans it ``horizon`` steps ahead of the followers (sim.rs `Leader::generate`)."""
    dt = P.dt
    h2 = 0.5 * dt
    sup = GuardedSupervisor()
    prev = None
    plan = []
    for m in range(n_plan):
        t = m * dt
        nom = {}

        def path_at(stage, t=t, nom=nom):
            if stage not in nom:
                nom[stage] = path.sample((t, t + h2, t + h2, t + dt)[stage])
            return nom[stage]

        now = sup.kinematics_now(field, t, lambda: path_at(0))
        if not _reference_ok(now):
            raise FloatingPointError(f"the leader's reference diverged at t = {t}: {now}")
        events = []

        def emit(kind, j, events=events):
            if len(events) < 3:
                events.append((kind, j))

        sup.supervise(P, field, m, t, now, prev, PathFuture(path, t, dt), emit)
        stages, z_next = sup.reference_stages(field, t, dt, lambda k, path_at=path_at: path_at(1 if k == 2 else k))
        if z_next is not None:
            sup.z = z_next
        prev = stages[0]
        plan.append((stages, [(t, "leader", kind, j) for kind, j in events], sup.kind, sup.mode_obstacle()))
    return plan


def simulate_guarded_policy(scenario=None, t_end=None, dt=None):
    """Runs ``scenario`` (tvset's dict form; default the paper preset) under the guarded policy
    with RK4 steps of ``dt`` over ``round(t_end / dt)`` steps. Returns the same dict as
    ``paper_policy_reference.simulate_paper_policy`` (``t``, ``states``, ``controls``, ``leader``,
    ``modes``, ``mode_obstacles``, ``final_states``, ``events``).

    Raises ``NotImplementedError`` for a waypoints path, ``FloatingPointError`` where tvset
    reports a divergence, ``ValueError`` for a malformed dict (tvset's full validation is not
    replicated)."""
    sc, dt, n_steps, path, offsets, xs, half_gamma, c0 = read_run(scenario, t_end, dt)
    P = Params(sc.get("avoidance") or {}, dt)
    field = Field([parse_obstacle(o) for o in sc.get("obstacles") or []], P.k)

    plan = _plan_leader(path, P, field, n_steps + P.horizon_steps + 1)
    return run_followers(
        plan, n_steps, dt, offsets, xs, half_gamma, c0,
        new_supervisor=GuardedSupervisor,
        supervise=lambda sup, n, t, now, prev, ox, oy, target, emit: sup.supervise(
            P, field, n, t, now, prev, FormationFuture(plan, n, ox, oy), emit),
        reference_stages=lambda sup, t, target: sup.reference_stages(field, t, dt, target),
    )


if __name__ == "__main__":
    ppr.main(simulate_guarded_policy, "guarded", __doc__)
