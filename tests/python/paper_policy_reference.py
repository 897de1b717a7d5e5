#!/usr/bin/env python3
"""An independent scalar implementation of ``tvset.simulate(..., policy="paper")``.

    python tests/python/paper_policy_reference.py           # one timed run of the paper preset
    python tests/python/paper_policy_reference.py --check   # and compare it with tvset

``simulate_paper_policy(scenario, t_end, dt)`` runs a scenario given in tvset's dict form
(``tvset.Scenario.paper().to_dict()``, or the same dict written by hand; missing fields take
tvset's defaults) under the paper's own avoidance rules, whatever the dict's
``avoidance.policy`` says. It is plain Python: one vehicle at a time, one step at a time, Python
floats (numpy only holds the recorded arrays). ``tests/python/test_paper_policy_reference.py``
checks tvset against it, bit for bit, on the paper preset and on perturbed scenarios; it is also
meant as the plain-Python baseline of ``benches/bench_python.py``'s paper-preset row (imported
from this file by path).

What it implements (equation numbers from the paper, restated in ``SPEC.md``):

* the leader's nominal path, a reference and not a dynamical system (Section IV):
  ``"sinusoid"``, ``x = x0 + v t``, ``y = y0 + A sin(w t)`` (the paper's ``x_L = t``,
  ``y_L = 2 sin(0.3 t)``), or ``"line"``, ``p = start + velocity t``; ``"waypoints"`` (a natural
  cubic spline) raises ``NotImplementedError``;
* any number of followers, planar double integrators ``η = [x, y, ẋ, ẏ]`` (eqs 23-26), with
  formation targets ``p_i = [x_L + l_xi, y_L + l_yi, ẋ_L, ẏ_L]`` (eq 28);
* the formation controller of eq 11 for the double integrator (eqs 23-33): ``V = eᵀPe``
  (eq 31), ``σ = Gᵀ V′ᵀ``, ``μ = V′(Aη − ṗ) + σᵀu_e + γV``, ``λ = μ² + |σ|⁴``,
  ``u = u_e − (c0 + (μ+√λ)/|σ|²)σ``, the gain rationalised as ``|σ|²/(√λ − μ)`` for ``μ < 0``
  (SPEC §2), ``√λ`` as ``hypot`` outside ``[1e-150, 1e150)`` and the tiny-``σ`` branch
  (SPEC §8); inputs so large that tvset rescales them (``|σ|²`` or ``|μ|`` ≥ 1e150) raise
  ``FloatingPointError`` instead;
* any number of obstacles: ellipses by their level function (eq 14) and gradient, the
  limit-cycle field ``f = H x̃ − l x̃`` (eqs 16, 20) with its Jacobian ``J = H − lI − x̃∇lᵀ``
  (acceleration ``J f``), integrated by RK4; the rotation as a signed ``omega``, or ``omega``
  or a mean ``speed`` (``ω = 2π v / perimeter``) with ``"direction": "ccw"`` or ``"cw"``
  (``"auto"``, and ``speed`` without a direction, which tvset resolves by a detour-cost search,
  raise ``NotImplementedError``);
* the quintic transitions of eq 35; the segment-ellipse "line-drawing" test (SPEC §5);
* the supervisor with the paper's rules literally (``policy="paper"``, SPEC §6): detection when
  a vehicle is inside the safety region ``l < k`` (at the step's end or on the cubic Hermite
  interpolant of ``l`` over the step; the most urgent obstacle, lowest level first); the leader
  goes onto the cycle solution started where it is by a quintic of ``T_in`` and leaves it, by a
  quintic of ``T_out`` to its nominal path, as soon as the segment to its virtual position
  misses the ellipse; a follower's target switches at once to the cycle solution through its
  position (eqs 36-38) and back to ``p_i`` when the same segment test passes; the liveness
  counter (a ``"blocked"`` event after ``max_revolutions`` turns of one encounter) that tvset
  keeps under both policies. Durations are ``max(round(T/dt), 1)`` steps, rounding half away
  from zero as Rust does;
* RK4 of the followers jointly with their cycle solutions, divergence reported as
  ``FloatingPointError`` where tvset raises ``SimulationError`` (a state beyond 1e100 or not
  finite).

The order of the floating-point operations follows tvset's Rust source
(``crates/tvset-core/src/{supervisor,limit_cycle,quintic,ellipse,obstacle,path,control,sim}.rs``)
operation by operation, so the two agree to the last bit: states, controls, modes, the leader's
reference and the event log (times included). tvset's broad phase (a grid over the safety
regions' bounding discs) is replaced by the same disc test over every obstacle, in index order,
which selects the same obstacles; its vectorised steps of idle followers perform the scalar
step's operations, so this one scalar step stands for both. Extreme magnitudes take ``hypot``
from the C library through ``ctypes`` (the function Rust's ``f64::hypot`` calls), falling back
on ``math.hypot``.
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import math
import time

import numpy as np

# --------------------------------------------------------------------------- the paper preset
# `tvset.Scenario.paper().to_dict()` (crates/tvset-core/src/scenario.rs `Scenario::paper`,
# `AvoidanceConfig::default()`); the test suite checks that the two agree.
PAPER_SCENARIO = {
    "name": "paper",
    "leader": {"path": {"kind": "sinusoid", "origin": [0.0, 0.0], "speed": 1.0, "amplitude": 2.0,
                        "frequency": 0.3}},
    "followers": [
        {"offset": [-5.0, 7.0], "initial_state": [-20.0, -2.0, -1.0, -2.0]},
        {"offset": [-12.0, 0.0], "initial_state": [-1.0, -10.0, 3.0, -2.0]},
    ],
    "controller": {"gamma": 0.2, "c0": 0.2},
    "obstacles": [
        {"center": [-15.0, 0.0], "a": 2.0, "b": 4.0, "phi": -0.8, "omega": -0.75},
        {"center": [-4.0, -6.0], "a": 2.0, "b": 4.0, "phi": 1.2, "omega": -0.32},
        {"center": [26.0, 1.5], "a": 2.0, "b": 4.0, "phi": -0.8, "omega": -0.22},
    ],
    "avoidance": {"policy": "guarded", "safety_level": 1.0, "transition_in": 1.0,
                  "transition_out": 2.0, "max_revolutions": 2.0, "lookahead": 6.0,
                  "emergency_time": 1.0},
    "simulation": {"t_end": 80.0, "dt": 0.01, "record_every": 1},
}

# The defaults of tvset's scenario schema (crates/tvset-core/src/scenario.rs, supervisor.rs).
_CONTROLLER_DEFAULTS = {"gamma": 0.2, "c0": 0.2}
_AVOIDANCE_DEFAULTS = {"safety_level": 1.0, "transition_in": 1.0, "transition_out": 2.0,
                       "max_revolutions": 2.0}
_SIMULATION_DEFAULTS = {"t_end": 80.0, "dt": 0.01}

NOMINAL, TRANSITION_IN, ON_CYCLE, TRANSITION_OUT = 0, 1, 2, 3
DIVERGENCE_LIMIT = 1e100  # crates/tvset-core/src/sim.rs


def round_half_away(x):
    """Rust's ``f64::round`` (half away from zero; Python's ``round`` rounds half to even)."""
    f = math.floor(x)
    r = f + 1.0 if x - f >= 0.5 else f  # x - floor(x) is exact here
    return int(r)


def _libm_hypot():
    try:
        lib = ctypes.CDLL(ctypes.util.find_library("m") or "libm.so.6")
        f = lib.hypot
        f.restype = ctypes.c_double
        f.argtypes = [ctypes.c_double, ctypes.c_double]
        return f
    except (OSError, AttributeError):
        return math.hypot


hypot = _libm_hypot()


# --------------------------------------------------------------------------- leader paths
class Sinusoid:
    """``x = x0 + v t``, ``y = y0 + A sin(w t)`` (path.rs `Sinusoid`)."""

    def __init__(self, origin, speed, amplitude, frequency):
        self.x0, self.y0 = float(origin[0]), float(origin[1])
        self.speed, self.amp, self.w = float(speed), float(amplitude), float(frequency)

    def sample(self, t):
        """Kinematics (x, y, ẋ, ẏ, ẍ, ÿ) at t."""
        w, amp = self.w, self.amp
        wt = w * t
        s, c = math.sin(wt), math.cos(wt)
        return (self.x0 + self.speed * t, self.y0 + amp * s,
                self.speed, amp * w * c,
                0.0, -amp * w * w * s)


class Line:
    """``p = start + velocity t`` (path.rs `Line`)."""

    def __init__(self, start, velocity):
        self.x0, self.y0 = float(start[0]), float(start[1])
        self.vx, self.vy = float(velocity[0]), float(velocity[1])

    def sample(self, t):
        return (self.x0 + self.vx * t, self.y0 + self.vy * t, self.vx, self.vy, 0.0, 0.0)


def leader_path(spec):
    """The path of a scenario dict's ``leader.path``."""
    kind = spec.get("kind")
    if kind == "sinusoid":
        return Sinusoid(spec.get("origin", (0.0, 0.0)), spec.get("speed", 1.0),
                        spec.get("amplitude", 2.0), spec.get("frequency", 0.3))
    if kind == "line":
        return Line(spec["start"], spec["velocity"])
    if kind == "waypoints":
        raise NotImplementedError("leader path 'waypoints' (natural cubic spline) is not implemented")
    raise ValueError(f"unknown leader path kind {kind!r}")


# --------------------------------------------------------------------------- ellipse (eq 14)
class Ellipse:
    def __init__(self, xc, yc, a, b, phi):
        if not (a > 0.0 and b > 0.0):
            raise ValueError(f"semi-axes must be > 0 (a = {a}, b = {b})")
        self.xc, self.yc, self.a, self.b = float(xc), float(yc), float(a), float(b)
        self.s, self.c = math.sin(phi), math.cos(phi)
        c, s = self.c, self.s
        ia2, ib2 = 1.0 / (a * a), 1.0 / (b * b)
        # Q = Rᵀ D R: l = x̃ᵀ Q x̃ − 1, ∇l = 2 Q x̃
        self.q00 = c * c * ia2 + s * s * ib2
        self.q01 = s * c * (ia2 - ib2)
        self.q11 = s * s * ia2 + c * c * ib2

    def to_unit(self, x, y):
        dx, dy = x - self.xc, y - self.yc
        return (dx * self.c + dy * self.s) / self.a, (-dx * self.s + dy * self.c) / self.b

    def level(self, x, y):
        u, v = self.to_unit(x, y)
        return u * u + v * v - 1.0

    def gradient(self, x, y):
        dx, dy = x - self.xc, y - self.yc
        return (2.0 * self.q00) * dx + (2.0 * self.q01) * dy, (2.0 * self.q01) * dx + (2.0 * self.q11) * dy

    def perimeter(self):
        """``4a E(e)`` by the arithmetic-geometric mean (ellipse.rs `Ellipse::perimeter`)."""
        an, bn = max(self.a, self.b), min(self.a, self.b)
        a2 = an * an
        total = 0.5 * (an - bn) * (an + bn)
        weight = 0.5
        eps = 2.220446049250313e-16  # f64::EPSILON
        for _ in range(64):
            c = 0.5 * (an - bn)
            if c <= eps * an:
                break
            nxt = 0.5 * (an + bn)
            bn = math.sqrt(an * bn)
            an = nxt
            weight *= 2.0
            total += weight * c * c
        return 2.0 * math.pi / an * (a2 - total)

    def line_interior_interval(self, p0, p1):
        """Segment parameters (s_lo, s_hi) where p0 + s (p1 - p0) is strictly inside, or None."""
        u0x, u0y = self.to_unit(*p0)
        u1x, u1y = self.to_unit(*p1)
        dx, dy = u1x - u0x, u1y - u0y
        a = dx * dx + dy * dy
        if a == 0.0:
            return None
        b = u0x * dx + u0y * dy
        c = (u0x * u0x + u0y * u0y) - 1.0
        cross = dx * u0y - dy * u0x
        disc = a - cross * cross  # B² − AC by Lagrange's identity
        if disc <= 0.0 or not (math.isfinite(disc) and math.isfinite(b) and math.isfinite(c)):
            return None
        q = -(b + math.copysign(1.0, b) * math.sqrt(disc))
        if q == 0.0:
            return None
        s1, s2 = q / a, c / q
        return (s1, s2) if s1 <= s2 else (s2, s1)

    def segment_min_level(self, p0, p1):
        """Minimum of l over the closed segment p0 -> p1 (a quadratic in the segment parameter)."""
        u0x, u0y = self.to_unit(*p0)
        u1x, u1y = self.to_unit(*p1)
        dx, dy = u1x - u0x, u1y - u0y
        dd = dx * dx + dy * dy
        if dd != dd or dd == 0.0:
            return (u0x * u0x + u0y * u0y) - 1.0
        s = -(u0x * dx + u0y * dy) / dd
        s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)  # f64::clamp (NaN stays NaN)
        px, py = u0x + s * dx, u0y + s * dy
        return (px * px + py * py) - 1.0

    def segment_hits_interior(self, p0, p1):
        """SPEC §5: does the closed segment p0 -> p1 pass through {l < 0}?"""
        u0, u1 = self.to_unit(*p0), self.to_unit(*p1)
        ex, ey = u1[0] - u0[0], u1[1] - u0[1]
        if p0 == p1 or ex * ex + ey * ey == 0.0:
            return self.level(*p0) < 0.0
        iv = self.line_interior_interval(p0, p1)
        return iv is not None and max(iv[0], 0.0) < min(iv[1], 1.0)


def cubic_min_on_unit(y0, d0, y1, d1):
    """Minimum over s in [0, 1] of the cubic Hermite polynomial (values y, slopes d)."""
    m = min(y0, y1)
    if d0 >= 0.0 and d1 <= 0.0:
        return m
    b = 3.0 * (y1 - y0) - 2.0 * d0 - d1
    c = 2.0 * (y0 - y1) + d0 + d1
    qa, qb, qc = 3.0 * c, 2.0 * b, d0
    if abs(qa) < 1e-300:
        if qb != 0.0:
            s = -qc / qb
            if 0.0 < s < 1.0:
                m = min(m, y0 + s * (d0 + s * (b + s * c)))
        return m
    disc = qb * qb - 4.0 * qa * qc
    if disc < 0.0:
        return m
    q = -0.5 * (qb + math.copysign(1.0, qb) * math.sqrt(disc))
    for s in (qc / q if q != 0.0 else math.nan, q / qa):
        if 0.0 < s < 1.0:
            m = min(m, y0 + s * (d0 + s * (b + s * c)))
    return m


def hermite_min_level(e, ka, kb, dt):
    """Minimum of l over a step from kinematics ka to kb (cubic interpolant of l, dl/dt); a step
    whose displacement its end velocities do not explain (|dp - (va + vb) dt/2| above half of
    |dp|: a reference that jumps) is judged by its chord too (SPEC §8)."""
    l0, l1 = e.level(ka[0], ka[1]), e.level(kb[0], kb[1])
    g0, g1 = e.gradient(ka[0], ka[1]), e.gradient(kb[0], kb[1])
    d0 = (g0[0] * ka[2] + g0[1] * ka[3]) * dt
    d1 = (g1[0] * kb[2] + g1[1] * kb[3]) * dt
    cubic = cubic_min_on_unit(l0, d0, l1, d1)
    dpx, dpy = kb[0] - ka[0], kb[1] - ka[1]
    h = 0.5 * dt
    rx, ry = dpx - h * (ka[2] + kb[2]), dpy - h * (ka[3] + kb[3])
    if rx * rx + ry * ry > 0.25 * (dpx * dpx + dpy * dpy):
        seg = e.segment_min_level((ka[0], ka[1]), (kb[0], kb[1]))
        # f64::min: a NaN argument gives the other.
        if cubic != cubic:
            return seg
        return cubic if seg != seg or cubic <= seg else seg
    return cubic


# --------------------------------------------------------------------------- limit cycle (eqs 16-20)
class LimitCycle:
    def __init__(self, e, omega):
        if omega == 0.0 or not math.isfinite(omega):
            raise ValueError(f"omega must be finite and non-zero (got {omega})")
        self.e, self.omega = e, omega
        a, b, c, s = e.a, e.b, e.c, e.s
        h11 = (a * a - b * b) * s * c
        h12 = a * a * c * c + b * b * s * s
        h21 = b * b * c * c + a * a * s * s
        k = omega / (a * b)
        self.h = (k * h11, -k * h12, k * h21, -k * h11)  # row-major H

    def field(self, x, y):
        """f = H x̃ − l x̃ at (x, y)."""
        e, h = self.e, self.h
        dx, dy = x - e.xc, y - e.yc
        l = e.level(x, y)
        return (h[0] * dx + h[1] * dy) - l * dx, (h[2] * dx + h[3] * dy) - l * dy

    def velocity_and_acceleration(self, x, y):
        """(f, J f) with J = H − l I − x̃ ∇lᵀ."""
        e, h = self.e, self.h
        dx, dy = x - e.xc, y - e.yc
        qx, qy = e.q00 * dx + e.q01 * dy, e.q01 * dx + e.q11 * dy
        l = (dx * qx + dy * qy) - 1.0
        gx, gy = 2.0 * qx, 2.0 * qy
        fx = (h[0] * dx + h[1] * dy) - l * dx
        fy = (h[2] * dx + h[3] * dy) - l * dy
        j00, j01 = (h[0] - l) - dx * gx, (h[1] - 0.0) - dx * gy
        j10, j11 = (h[2] - 0.0) - dy * gx, (h[3] - l) - dy * gy
        return fx, fy, j00 * fx + j01 * fy, j10 * fx + j11 * fy

    def kinematics(self, x, y):
        fx, fy, ax, ay = self.velocity_and_acceleration(x, y)
        return (x, y, fx, fy, ax, ay)

    def rk4_step(self, x, y, dt):
        h2 = 0.5 * dt
        k1 = self.field(x, y)
        k2 = self.field(x + h2 * k1[0], y + h2 * k1[1])
        k3 = self.field(x + h2 * k2[0], y + h2 * k2[1])
        k4 = self.field(x + dt * k3[0], y + dt * k3[1])
        c6 = dt / 6.0
        return (x + c6 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
                y + c6 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]))


def obstacle_omega(spec, e):
    """The signed angular rate of an obstacle dict (scenario.rs `ObstacleSpec::obstacle`)."""
    omega, speed, direction = spec.get("omega"), spec.get("speed"), spec.get("direction")
    if omega is not None and speed is not None:
        raise ValueError("an obstacle takes either omega or speed, not both")
    if omega is None and speed is None:
        raise ValueError("an obstacle needs omega or speed")
    if direction == "auto" or (direction is None and speed is not None):
        raise NotImplementedError("obstacles with \"direction\": \"auto\" (a speed without a direction "
                                  "means auto) are not implemented")
    if speed is not None:
        if not speed > 0.0:
            raise ValueError(f"speed must be > 0 (got {speed})")
        rate = math.tau * speed / e.perimeter()
    else:
        rate = float(omega)
    if direction is None:
        return rate
    if not rate > 0.0:
        raise ValueError(f"with a direction, omega must be a magnitude > 0 (got {rate})")
    if direction == "ccw":
        return rate
    if direction == "cw":
        return -rate
    raise ValueError(f"unknown direction {direction!r}")


# --------------------------------------------------------------------------- quintic (eq 35)
class Quintic:
    """x(τ) = Σ b_k τ^k, τ = (t − t0)/T, joining kinematics (pos, vel, acc) at t0 and t1."""

    def __init__(self, t0, t1, start, end):
        T = t1 - t0
        if not (T > 0.0 and math.isfinite(T)):
            raise FloatingPointError(f"quintic of duration {T}")
        self.t0, self.inv_t = t0, 1.0 / T
        self.b = []
        for ax in (0, 1):
            p0, v0, a0 = start[ax], start[2 + ax], start[4 + ax]
            p1, v1, a1 = end[ax], end[2 + ax], end[4 + ax]
            b0, b1, b2 = p0, v0 * T, a0 * (0.5 * T * T)
            P = p1 - (b0 + b1 + b2)
            V = (v1 - v0 - a0 * T) * T
            A = (a1 - a0) * (T * T)
            coeffs = (b0, b1, b2, 10.0 * P - 4.0 * V + 0.5 * A, -15.0 * P + 7.0 * V - A, 6.0 * P - 3.0 * V + 0.5 * A)
            if not all(math.isfinite(v) for v in coeffs):
                # (tvset then tries shorter transitions; not replicated)
                raise FloatingPointError(f"quintic with non-finite coefficients at t = {t0}")
            self.b.append(coeffs)

    def eval(self, t):
        s, it = (t - self.t0) * self.inv_t, self.inv_t
        out = [0.0] * 6
        for ax, (b0, b1, b2, b3, b4, b5) in enumerate(self.b):
            out[ax] = b0 + s * (b1 + s * (b2 + s * (b3 + s * (b4 + s * b5))))
            out[2 + ax] = (b1 + s * (2.0 * b2 + s * (3.0 * b3 + s * (4.0 * b4 + s * 5.0 * b5)))) * it
            out[4 + ax] = (2.0 * b2 + s * (6.0 * b3 + s * (12.0 * b4 + s * 20.0 * b5))) * (it * it)
        return tuple(out)


# --------------------------------------------------------------------------- eq 11 (double integrator)
def sqrt_lambda(mu, s):
    """√λ = √(μ² + |σ|⁴), as hypot outside the range where the squares are safe (SPEC §8)."""
    am = abs(mu)
    if s < 1e150 and am < 1e150 and (s > 1e-150 or am > 1e-150):
        return math.sqrt(mu * mu + s * s)
    return hypot(mu, s)


def control(x, ref, half_gamma, c0):
    """u of eq 11 for the state x = [x, y, ẋ, ẏ] tracking the reference ref = (pos, vel, acc):
    target p = [pos, vel] (eq 28 or 37), its rate ṗ = [vel, acc], feed-forward u_e = acc."""
    p = ref[0:4]
    pd = ref[2:6]
    ue = ref[4:6]
    ex, ey, evx, evy = x[0] - p[0], x[1] - p[1], x[2] - p[2], x[3] - p[3]  # e = η − p (eq 30)
    gx, gy = 2.0 * ex + evx, 2.0 * ey + evy  # V′ᵀ = (P + Pᵀ) e = [g, σ]
    sx, sy = ex + 2.0 * evx, ey + 2.0 * evy  # σ = Gᵀ V′ᵀ
    v2 = (ex * gx + ey * gy) + (evx * sx + evy * sy)  # 2V = eᵀ V′ᵀ (eq 31)
    # μ = V′ f + ∂V/∂t + σᵀ u_e − w(V) = g·(v − ṗ_pos) + σ·(u_e − ṗ_vel) + γ V
    mu = gx * (x[2] - pd[0]) + gy * (x[3] - pd[1]) + sx * (ue[0] - pd[2]) + sy * (ue[1] - pd[3]) \
        + half_gamma * v2
    s = sx * sx + sy * sy
    if sx == 0.0 and sy == 0.0:
        return ue
    if not (s < 1e150 and abs(mu) < 1e150):
        raise FloatingPointError(f"control out of range: |σ|² = {s}, μ = {mu}")
    if mu > 0.0 and s < 1e-200:  # tiny σ: apply the gain as ((μ + √λ)/|σ|)·σ/|σ|
        n = hypot(sx, sy)
        r = (mu + sqrt_lambda(mu, s)) / n
        return ue[0] - c0 * sx - r * (sx / n), ue[1] - c0 * sy - r * (sy / n)
    root = sqrt_lambda(mu, s)
    if mu >= 0.0:
        gain = 0.0 if s == 0.0 else (mu + root) / s
    else:
        gain = s / (root - mu)  # (μ + √λ)/|σ|² without the cancellation
    return ue[0] - (c0 + gain) * sx, ue[1] - (c0 + gain) * sy


# --------------------------------------------------------------------------- the supervisor (paper policy)
class Context:
    """What every supervisor reads: the obstacles, the step and the durations in steps."""

    def __init__(self, ellipses, cycles, dt, safety_level, t_in, t_out, max_revolutions):
        if not safety_level > 0.0:
            raise ValueError(f"safety_level must be > 0 (got {safety_level})")
        self.ellipses, self.cycles, self.dt = ellipses, cycles, dt
        self.k = safety_level
        self.max_revolutions = max_revolutions
        self.in_steps = max(round_half_away(t_in / dt), 1)
        self.out_steps = max(round_half_away(t_out / dt), 1)
        # tvset's broad phase: the bounding disc of each safety region (obstacle.rs)
        s = math.sqrt(1.0 + safety_level)
        self.reach = [max(e.a, e.b) * s * (1.0 + 1e-9) for e in ellipses]


class Supervisor:
    """Nominal -> TransitionIn -> OnCycle -> TransitionOut -> Nominal (paper's rules)."""

    def __init__(self, leader):
        self.leader = leader
        self.kind = NOMINAL
        self.obstacle = -1
        self.quintic = None
        self.end_step = 0
        self.z = (0.0, 0.0)
        self.angle = 0.0
        self.last_angle = 0.0
        self.blocked = False

    def mode_obstacle(self):
        return -1 if self.kind == NOMINAL else self.obstacle

    def start_cycle(self, ellipses):
        u = ellipses[self.obstacle].to_unit(*self.z)
        self.last_angle = math.atan2(u[1], u[0])

    def supervise(self, ctx, step, t, now, prev, virtual_at, emit):
        ellipses, cycles, dt = ctx.ellipses, ctx.cycles, ctx.dt
        # 1. transitions that end now
        if self.kind == TRANSITION_IN and step >= self.end_step:
            self.kind, self.quintic = ON_CYCLE, None
            self.start_cycle(ellipses)
            emit("reached_cycle", self.obstacle)
        elif self.kind == TRANSITION_OUT and step >= self.end_step:
            self.kind, self.quintic = NOMINAL, None
            emit("rejoined", self.obstacle)
        # 2. on the cycle: liveness count, then the exit test
        if self.kind == ON_CYCLE:
            j = self.obstacle
            e = ellipses[j]
            u = e.to_unit(*self.z)
            a = math.atan2(u[1], u[0])
            d = a - self.last_angle
            if d > math.pi:
                d -= math.tau
            elif d < -math.pi:
                d += math.tau
            self.angle += abs(d)
            self.last_angle = a
            if not self.blocked and abs(self.angle) >= math.tau * ctx.max_revolutions:
                self.blocked = True
                emit("blocked", j)
            # exit as soon as the segment to the virtual position misses the ellipse
            v0 = virtual_at(0)
            if not e.segment_hits_interior((now[0], now[1]), (v0[0], v0[1])):
                if self.leader:  # a quintic to the nominal path, T_out later
                    n = ctx.out_steps
                    self.quintic = Quintic(t, t + n * dt, now, virtual_at(n))
                    emit("leaving", j)
                    self.kind, self.end_step = TRANSITION_OUT, step + n
                else:  # the follower's target is p_i again at once
                    emit("leaving", j)
                    self.kind, self.quintic, self.end_step = NOMINAL, None, step
            return
        # 3. detection: inside the safety region l < k (at the step's end or over the step)
        if self.kind != NOMINAL:
            return
        k = ctx.k
        step_len = 0.0
        if prev is not None:
            sx, sy = now[0] - prev[0], now[1] - prev[1]
            step_len = math.sqrt(sx * sx + sy * sy)
        best = None  # (level, obstacle): the most urgent, lowest level (ties: lowest index)
        for j, e in enumerate(ellipses):
            # (tvset's broad phase: the bounding disc of the safety region, widened by the step)
            r = ctx.reach[j] + step_len
            dx, dy = now[0] - e.xc, now[1] - e.yc
            if not dx * dx + dy * dy <= r * r:
                continue
            l = hermite_min_level(e, prev, now, dt) if prev is not None else e.level(now[0], now[1])
            if l < k and (best is None or l < best[0]):
                best = (l, j)
        if best is None:
            return
        j = best[1]
        cycle = cycles[j]
        self.obstacle, self.angle = j, 0.0
        if self.leader:
            # a quintic of T_in onto the cycle solution started where the leader is
            n = ctx.in_steps
            z = (now[0], now[1])
            for _ in range(n):
                z = cycle.rk4_step(z[0], z[1], dt)
            self.quintic = Quintic(t, t + n * dt, now, cycle.kinematics(*z))
            self.kind, self.z, self.end_step = TRANSITION_IN, z, step + n
            emit("detected", j)
        else:
            # eqs 36-38: the target set becomes the cycle solution through the follower
            self.kind, self.quintic, self.z = ON_CYCLE, None, (now[0], now[1])
            self.start_cycle(ellipses)
            emit("detected", j)
            emit("reached_cycle", j)

    def reference_stages(self, ctx, t, nominal):
        """The reference's kinematics at the RK4 stages t, t+dt/2, t+dt/2, t+dt, and the cycle
        state after the step (or None)."""
        dt = ctx.dt
        h2 = 0.5 * dt
        if self.kind == NOMINAL:
            return [nominal(0), nominal(1), nominal(2), nominal(3)], None
        if self.kind in (TRANSITION_IN, TRANSITION_OUT):
            mid = self.quintic.eval(t + h2)
            return [self.quintic.eval(t), mid, mid, self.quintic.eval(t + dt)], None
        cycle = ctx.cycles[self.obstacle]
        z = self.z
        c1 = cycle.kinematics(*z)
        c2 = cycle.kinematics(z[0] + h2 * c1[2], z[1] + h2 * c1[3])
        c3 = cycle.kinematics(z[0] + h2 * c2[2], z[1] + h2 * c2[3])
        c4 = cycle.kinematics(z[0] + dt * c3[2], z[1] + dt * c3[3])
        c6 = dt / 6.0
        z_next = (z[0] + c6 * (c1[2] + 2.0 * c2[2] + 2.0 * c3[2] + c4[2]),
                  z[1] + c6 * (c1[3] + 2.0 * c2[3] + 2.0 * c3[3] + c4[3]))
        return [c1, c2, c3, c4], z_next


# --------------------------------------------------------------------------- the simulation
def _reference_ok(k):
    return all(abs(v) <= DIVERGENCE_LIMIT for v in k)  # (False for NaN)


def _plan_leader(path, ctx, n_steps):
    """The leader's reference at every step: (stages, events, mode, obstacle) per step.

    tvset plans the virtual leader ahead of the followers (it does not depend on them): at each
    step the supervisor runs at the reference's current kinematics, then the reference is
    evaluated at the four RK4 stages."""
    dt = ctx.dt
    h2 = 0.5 * dt
    sup = Supervisor(leader=True)
    prev = None
    plan = []
    for n in range(n_steps + 1):
        t = n * dt
        nom = {}

        def path_at(stage, t=t, nom=nom):
            if stage not in nom:
                nom[stage] = path.sample((t, t + h2, t + h2, t + dt)[stage])
            return nom[stage]

        if sup.kind == NOMINAL:
            now = path_at(0)
        elif sup.kind == ON_CYCLE:
            now = ctx.cycles[sup.obstacle].kinematics(*sup.z)
        else:
            now = sup.quintic.eval(t)
        if not _reference_ok(now):
            raise FloatingPointError(f"the leader's reference diverged at t = {t}: {now}")
        events = []
        sup.supervise(ctx, n, t, now, prev,
                      lambda k, t=t, path_at=path_at: path_at(0) if k == 0 else path.sample(t + k * dt),
                      lambda kind, j, t=t, events=events: events.append((t, "leader", kind, j)))
        stages, z_next = sup.reference_stages(ctx, t, lambda k, path_at=path_at: path_at(1 if k == 2 else k))
        if z_next is not None:
            sup.z = z_next
        prev = stages[0]
        plan.append((stages, events, sup.kind, sup.mode_obstacle()))
    return plan


def _get(d, key, defaults):
    v = d.get(key)
    return defaults[key] if v is None else v


def simulate_paper_policy(scenario=None, t_end=None, dt=None):
    """Runs ``scenario`` (tvset's dict form; default the paper preset) under the paper policy
    with RK4 steps of ``dt`` over ``round(t_end / dt)`` steps (defaults: the dict's
    ``simulation`` section, else 80 and 0.01).

    Returns a dict of what ``tvset.simulate(..., policy="paper", record_every=1)`` records:
    ``t`` (n+1,), ``states`` (n+1, q, 4) follower states [x, y, ẋ, ẏ] at every step,
    ``controls`` (n+1, q, 2) the control at each step's start, ``leader`` (n+1, 6) the leader's
    reference (x, y, ẋ, ẏ, ẍ, ÿ), ``modes`` (n+1, q+1) uint8 and ``mode_obstacles`` (n+1, q+1)
    int32 (leader first), ``final_states`` (q, 4), and ``events``, a list of
    ``(t, vehicle, kind, obstacle)`` with ``vehicle`` ``"leader"`` or the follower's index.

    Raises ``NotImplementedError`` for a waypoints path or an ``"auto"`` obstacle direction,
    ``FloatingPointError`` where tvset reports a divergence (or leaves the paths replicated
    here), ``ValueError`` for a malformed dict (tvset's full validation is not replicated:
    overlapping obstacles or a vehicle starting inside one are not rejected here).
    """
    sc, dt, n_steps, path, offsets, xs, half_gamma, c0 = read_run(scenario, t_end, dt)
    ellipses, cycles = [], []
    for o in sc.get("obstacles") or []:
        e = Ellipse(o["center"][0], o["center"][1], o["a"], o["b"], float(o.get("phi") or 0.0))
        ellipses.append(e)
        cycles.append(LimitCycle(e, obstacle_omega(o, e)))
    av = sc.get("avoidance") or {}
    ctx = Context(ellipses, cycles, dt,
                  float(_get(av, "safety_level", _AVOIDANCE_DEFAULTS)),
                  float(_get(av, "transition_in", _AVOIDANCE_DEFAULTS)),
                  float(_get(av, "transition_out", _AVOIDANCE_DEFAULTS)),
                  float(_get(av, "max_revolutions", _AVOIDANCE_DEFAULTS)))

    plan = _plan_leader(path, ctx, n_steps)
    return run_followers(
        plan, n_steps, dt, offsets, xs, half_gamma, c0,
        new_supervisor=lambda: Supervisor(leader=False),
        supervise=lambda sup, n, t, now, prev, ox, oy, target, emit: sup.supervise(ctx, n, t, now, prev, target, emit),
        reference_stages=lambda sup, t, target: sup.reference_stages(ctx, t, target),
    )


def read_run(scenario, t_end, dt):
    """What both references read of a scenario dict (default the paper preset) besides the
    obstacles and the supervisor's settings: ``(scenario, dt, n_steps, leader path, offsets,
    initial states, γ/2, c0)``, with ``t_end`` and ``dt`` defaulting to its ``simulation``
    section, else 80 and 0.01, and ``n_steps = round(t_end / dt)`` rounded as Rust rounds."""
    sc = PAPER_SCENARIO if scenario is None else scenario
    sim = sc.get("simulation") or {}
    t_end = float(_get(sim, "t_end", _SIMULATION_DEFAULTS) if t_end is None else t_end)
    dt = float(_get(sim, "dt", _SIMULATION_DEFAULTS) if dt is None else dt)
    if not (dt > 0.0 and math.isfinite(dt) and t_end >= 0.0 and math.isfinite(t_end)):
        raise ValueError(f"need dt > 0 and t_end >= 0, finite (dt = {dt}, t_end = {t_end})")
    n_steps = round_half_away(t_end / dt)

    path = leader_path(sc["leader"]["path"])
    followers = sc["followers"]
    if not followers:
        raise ValueError("at least one follower")
    offsets = [(float(f["offset"][0]), float(f["offset"][1])) for f in followers]
    xs = [tuple(float(v) for v in f["initial_state"]) for f in followers]
    ctrl = sc.get("controller") or {}
    gamma, c0 = float(_get(ctrl, "gamma", _CONTROLLER_DEFAULTS)), float(_get(ctrl, "c0", _CONTROLLER_DEFAULTS))
    if not (0.0 < gamma <= 1.0 and c0 > 0.0):
        raise ValueError(f"need gamma in (0, 1] and c0 > 0 (gamma = {gamma}, c0 = {c0})")
    return sc, dt, n_steps, path, offsets, xs, 0.5 * gamma, c0


def run_followers(plan, n_steps, dt, offsets, xs, half_gamma, c0, new_supervisor, supervise, reference_stages):
    """The followers' run against the leader's planned reference ``plan`` (per step: its four
    RK4 stages, events, mode and obstacle), as sim.rs steps them under either policy: at each
    step the supervisor (``supervise(sup, n, t, now, prev, ox, oy, formation_target, emit)``,
    at most four events per follower and step, as tvset keeps), the reference's stages
    (``reference_stages(sup, t, formation_target)``), the record, then RK4 of eq 11. Returns
    :func:`recording`'s dict."""
    h2, c6 = 0.5 * dt, dt / 6.0
    q = len(offsets)
    sups = [new_supervisor() for _ in range(q)]
    prevs = [None] * q
    # initial accelerations: the control the formation target asks for at t = 0
    s0 = plan[0][0][0]
    accs = []
    for x, (ox, oy) in zip(xs, offsets):
        if not all(math.isfinite(v) and abs(v) <= DIVERGENCE_LIMIT for v in x):
            raise FloatingPointError(f"initial state {x} beyond the divergence limit")
        accs.append(control(x, (s0[0] + ox, s0[1] + oy) + s0[2:], half_gamma, c0))

    events = []
    state_rows, control_rows, mode_rows, obstacle_rows, leader_rows = [], [], [], [], []
    for n in range(n_steps + 1):
        t = n * dt
        final = n == n_steps  # the last record: switching rules, no step
        lstages, levents, lmode, lobstacle = plan[n]
        events.extend(levents)
        leader_rows.append(lstages[0])
        modes_now, obstacles_now = [lmode], [lobstacle]
        for i in range(q):
            ox, oy = offsets[i]
            x1 = xs[i]
            sup = sups[i]

            def formation_target(k, ox=ox, oy=oy):  # eq 28 at RK4 stage k
                s = lstages[k]
                return (s[0] + ox, s[1] + oy, s[2], s[3], s[4], s[5])

            def emit(kind, j, t=t, i=i, mine=[]):  # (at most four events per follower and step)
                if len(mine) < 4:
                    mine.append(None)
                    events.append((t, i, kind, j))

            now = (x1[0], x1[1], x1[2], x1[3], accs[i][0], accs[i][1])
            supervise(sup, n, t, now, prevs[i], ox, oy, formation_target, emit)
            refs, z_next = reference_stages(sup, t, formation_target)
            u1 = control(x1, refs[0], half_gamma, c0)
            state_rows.append(x1)
            control_rows.append(u1)
            modes_now.append(sup.kind)
            obstacles_now.append(sup.mode_obstacle())
            if final:
                continue
            k1 = (x1[2], x1[3], u1[0], u1[1])
            x2 = tuple(x1[m] + h2 * k1[m] for m in range(4))
            u2 = control(x2, refs[1], half_gamma, c0)
            k2 = (x2[2], x2[3], u2[0], u2[1])
            x3 = tuple(x1[m] + h2 * k2[m] for m in range(4))
            u3 = control(x3, refs[2], half_gamma, c0)
            k3 = (x3[2], x3[3], u3[0], u3[1])
            x4 = tuple(x1[m] + dt * k3[m] for m in range(4))
            u4 = control(x4, refs[3], half_gamma, c0)
            k4 = (x4[2], x4[3], u4[0], u4[1])
            x_new = tuple(x1[m] + c6 * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + k4[m]) for m in range(4))
            if not all(abs(v) <= DIVERGENCE_LIMIT for v in x_new + u1 + u2 + u3 + u4):
                raise FloatingPointError(f"follower {i} diverged in the step from t = {t}: {x_new}")
            xs[i] = x_new
            if z_next is not None:
                sup.z = z_next
            prevs[i] = (x1[0], x1[1], x1[2], x1[3], u1[0], u1[1])
            accs[i] = u4
        mode_rows.append(modes_now)
        obstacle_rows.append(obstacles_now)

    return recording(n_steps, dt, q, state_rows, control_rows, leader_rows, mode_rows, obstacle_rows, events)


def recording(n_steps, dt, q, state_rows, control_rows, leader_rows, mode_rows, obstacle_rows, events):
    """The per-step rows of a run as the dict of arrays that both references return (the layout
    of ``tvset.SimResult``: see :func:`simulate_paper_policy`)."""
    states = np.array(state_rows, dtype=np.float64).reshape(n_steps + 1, q, 4)
    return dict(
        t=np.arange(n_steps + 1) * dt,  # (n·dt: the same products as tvset's)
        states=states,
        controls=np.array(control_rows, dtype=np.float64).reshape(n_steps + 1, q, 2),
        leader=np.array(leader_rows, dtype=np.float64).reshape(n_steps + 1, 6),
        modes=np.array(mode_rows, dtype=np.uint8),
        mode_obstacles=np.array(obstacle_rows, dtype=np.int32),
        final_states=states[-1].copy(),
        events=events,
    )


# --------------------------------------------------------------------------- cross-check
RECORDED = ("t", "states", "controls", "leader", "modes", "mode_obstacles")


def tvset_events(result):
    """A ``tvset.SimResult``'s event log as ``(t, vehicle, kind, obstacle)`` tuples."""
    return [(e["t"], e["vehicle"], e["kind"], e["obstacle"]) for e in result.events]


def first_difference(ours, result):
    """The first disagreement between a run of :func:`simulate_paper_policy` and a
    ``tvset.SimResult`` of the same scenario, bit for bit, as a message; ``None`` if none.

    Arrays are compared by their bits (so ``-0.0`` and ``0.0`` differ), record by record; the
    event logs as sequences of ``(t, vehicle, kind, obstacle)`` (times compared exactly)."""
    msgs = []
    for name in RECORDED:
        a, b = np.asarray(ours[name]), np.asarray(getattr(result, name))
        if a.shape != b.shape:
            msgs.append(f"{name}: shape {a.shape} (reference) vs {b.shape} (tvset)")
            continue
        if a.dtype.kind == "f":
            same = a.view(np.uint64) == b.view(np.uint64)
        else:
            same = a == b
        if not same.all():
            rows = np.flatnonzero(~same.reshape(len(a), -1).all(axis=1))
            k = int(rows[0])
            with np.errstate(invalid="ignore"):
                delta = np.max(np.abs(a.astype(float) - b.astype(float)))
            msgs.append(f"{name}: {len(rows)} records differ, the first at step {k} (t = {float(ours['t'][k])!r}); "
                        f"reference {a[k].tolist()} vs tvset {b[k].tolist()}; max |difference| {delta:.3e}")
    mine, theirs = ours["events"], tvset_events(result)
    if mine != theirs:
        for k, (a, b) in enumerate(zip(mine, theirs)):
            if a != b:
                msgs.append(f"events: first difference at event {k}: reference {a}, tvset {b}")
                break
        else:
            msgs.append(f"events: one log is a prefix of the other (lengths {len(mine)} reference, "
                        f"{len(theirs)} tvset)")
    return "; ".join(msgs) or None


def check(t_end, dt, simulate=None, policy="paper"):
    """Times one run of the reference (``simulate``, default :func:`simulate_paper_policy`) and
    of ``tvset.simulate(..., policy=policy)`` on the paper preset, prints how they differ, and
    returns whether they agree bit for bit."""
    import tvset

    simulate = simulate or simulate_paper_policy
    t0 = time.perf_counter()
    ours = simulate(PAPER_SCENARIO, t_end, dt)
    t_python = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref = tvset.simulate(tvset.Scenario.paper(), t_end=t_end, dt=dt, policy=policy, record_every=1)
    t_tvset = time.perf_counter() - t0
    print(f"reference (scalar Python, {policy} policy): {t_python:.3f} s    tvset.simulate: {t_tvset * 1e3:.2f} ms"
          f"    ratio {t_python / t_tvset:.0f}x")
    ds = np.abs(ours["states"] - ref.states)
    dl = np.abs(ours["leader"] - ref.leader)
    print(f"max |state difference|, followers over {len(ref.t)} records: {ds.max():.3e}"
          f"   (bit-identical entries: {np.mean(ds == 0.0) * 100:.2f} %)")
    print(f"max |leader reference difference|:                {dl.max():.3e}")
    print(f"events: {len(ours['events'])} (reference) vs {len(ref.events)} (tvset)")
    diff = first_difference(ours, ref)
    print("bit for bit: " + ("identical (t, states, controls, leader, modes, mode_obstacles, events)"
                             if diff is None else "DIFFERENT: " + diff))
    return diff is None


def main(simulate=None, policy="paper", doc=None):
    """The command line of a reference: one timed run, or ``--check`` against tvset."""
    simulate = simulate or simulate_paper_policy
    ap = argparse.ArgumentParser(description=(doc or __doc__).split("\n")[0])
    ap.add_argument("--check", action="store_true", help=f"compare with tvset.simulate(policy='{policy}')")
    ap.add_argument("--t-end", type=float, default=80.0)
    ap.add_argument("--dt", type=float, default=0.01)
    args = ap.parse_args()
    if args.check:
        raise SystemExit(0 if check(args.t_end, args.dt, simulate, policy) else 1)
    t0 = time.perf_counter()
    r = simulate(PAPER_SCENARIO, args.t_end, args.dt)
    print(f"one run: {time.perf_counter() - t0:.3f} s, {len(r['events'])} events, "
          f"final states {r['final_states'].tolist()}")


if __name__ == "__main__":
    main()
