"""Independent numpy implementations of what tvset computes, written from the paper (and
SPEC.md) without looking at the Rust code. The tests compare the package against these."""

from __future__ import annotations

import numpy as np


def rotation(phi: float) -> np.ndarray:
    """R = [[cos φ, sin φ], [−sin φ, cos φ]] (the frame of eq 14)."""
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, s], [-s, c]])


def level(center, a, b, phi, points) -> np.ndarray:
    """Eq 14: l = ((x̃ cos φ + ỹ sin φ)/a)² + ((−x̃ sin φ + ỹ cos φ)/b)² − 1."""
    d = np.asarray(points, dtype=float) - np.asarray(center, dtype=float)
    c, s = np.cos(phi), np.sin(phi)
    u = (d[..., 0] * c + d[..., 1] * s) / a
    v = (-d[..., 0] * s + d[..., 1] * c) / b
    return u**2 + v**2 - 1.0


def gradient(center, a, b, phi, points) -> np.ndarray:
    """∇l = 2 Rᵀ D R x̃ with D = diag(1/a², 1/b²)."""
    d = np.asarray(points, dtype=float) - np.asarray(center, dtype=float)
    r = rotation(phi)
    q = r.T @ np.diag([1.0 / a**2, 1.0 / b**2]) @ r
    return 2.0 * d @ q.T


def h_matrix(a, b, phi, omega) -> np.ndarray:
    """H of eq 20."""
    c, s = np.cos(phi), np.sin(phi)
    h11 = (a**2 - b**2) * s * c
    h12 = a**2 * c**2 + b**2 * s**2
    h21 = b**2 * c**2 + a**2 * s**2
    return (omega / (a * b)) * np.array([[h11, -h12], [h21, -h11]])


def field(center, a, b, phi, omega, points) -> np.ndarray:
    """Eqs 16/20: f = H x̃ − l x̃."""
    d = np.asarray(points, dtype=float) - np.asarray(center, dtype=float)
    lv = level(center, a, b, phi, points)
    return d @ h_matrix(a, b, phi, omega).T - lv[..., None] * d


def jacobian(center, a, b, phi, omega, points) -> np.ndarray:
    """J = H − l I − x̃ ∇lᵀ."""
    d = np.asarray(points, dtype=float) - np.asarray(center, dtype=float)
    lv = level(center, a, b, phi, points)
    g = gradient(center, a, b, phi, points)
    h = h_matrix(a, b, phi, omega)
    return h[None] - lv[:, None, None] * np.eye(2)[None] - d[:, :, None] * g[:, None, :]


def on_cycle(center, a, b, phi, omega, t):
    """Eq 17 and its exact derivative (eq 18 with its sign error corrected)."""
    c, s = np.cos(phi), np.sin(phi)
    cw, sw = np.cos(omega * t), np.sin(omega * t)
    pos = np.stack([a * c * cw - b * s * sw, a * s * cw + b * c * sw], axis=-1)
    vel = np.stack(
        [-omega * (a * c * sw + b * s * cw), omega * (-a * s * sw + b * c * cw)], axis=-1
    )
    return np.asarray(center, dtype=float) + pos, vel


def segment_min_level(center, a, b, phi, p0, p1, samples: int = 4001):
    """Minimum of l over a dense sampling of the segment, and a bound on how far the true
    minimum can lie below it (l is quadratic along the segment)."""
    s = np.linspace(0.0, 1.0, samples)
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    pts = p0[None, :] + s[:, None] * (p1 - p0)[None, :]
    lv = level(center, a, b, phi, pts)
    # l(s) = A s² + ..., with A = |R (p1 − p0) / (a, b)|²; between samples the quadratic dips
    # at most A h²/8 below the sampled values.
    d = rotation(phi) @ (p1 - p0)
    curvature = (d[0] / a) ** 2 + (d[1] / b) ** 2
    h = 1.0 / (samples - 1)
    return float(lv.min()), curvature * h * h / 8.0


def quintic_coefficients(t0, t1, start, end) -> np.ndarray:
    """Solve eq 35's 6x6 boundary-value system per axis in the normalised time τ = Δt/T.

    Returns the coefficients b_k of x(τ) = Σ b_k τ^k, shape (6, 2)."""
    T = t1 - t0
    start = np.asarray(start, dtype=float)
    end = np.asarray(end, dtype=float)
    rows = []
    for tau in (0.0, 1.0):
        rows.append([tau**k for k in range(6)])
        rows.append([k * tau ** (k - 1) if k >= 1 else 0.0 for k in range(6)])
        rows.append([k * (k - 1) * tau ** (k - 2) if k >= 2 else 0.0 for k in range(6)])
    m = np.array(rows)
    # Derivatives in τ are T (resp. T²) times those in t.
    scale = np.array([1.0, T, T * T])
    rhs = np.concatenate([start * scale[:, None], end * scale[:, None]])
    return np.linalg.solve(m, rhs)


def quintic_eval(t0, t1, coeffs, t):
    """Position, velocity and acceleration of x(τ) = Σ b_k τ^k at times t."""
    T = t1 - t0
    tau = (np.atleast_1d(np.asarray(t, dtype=float)) - t0) / T
    k = np.arange(6)
    pw = lambda e: np.where(e >= 0, tau[:, None] ** np.maximum(e, 0), 0.0)  # noqa: E731
    pos = pw(k[None, :]) @ coeffs
    vel = (k[None, :] * pw(k[None, :] - 1)) @ coeffs / T
    acc = (k[None, :] * (k[None, :] - 1) * pw(k[None, :] - 2)) @ coeffs / T**2
    return pos, vel, acc


# The double integrator (eqs 23-26) and the Lyapunov function of eqs 30-31.
A_MAT = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0], [0, 0, 0, 0]], dtype=float)
B_MAT = np.array([[0, 0], [0, 0], [1, 0], [0, 1]], dtype=float)
P_MAT = np.array([[1, 0, 1, 0], [0, 1, 0, 1], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)


def lyapunov(e) -> np.ndarray:
    """V = eᵀ P e (eq 31)."""
    e = np.atleast_2d(e)
    return np.einsum("ni,ij,nj->n", e, P_MAT, e)


def lyapunov_gradient(e) -> np.ndarray:
    """V′ᵀ = (P + Pᵀ) e."""
    return np.atleast_2d(e) @ (P_MAT + P_MAT.T).T


def control_terms(gamma, c0, state, target, target_rate, feedforward):
    """Eq 11 with eqs 30-33, row by row: returns (u, V, sigma, mu, sqrt_lambda).

    The gain (μ + √λ)/|σ|² is evaluated as |σ|²/(√λ − μ) for μ < 0 (SPEC §2, the same value
    without the cancellation)."""
    state, target = np.atleast_2d(state), np.atleast_2d(target)
    target_rate, ue = np.atleast_2d(target_rate), np.atleast_2d(feedforward)
    n = max(len(state), len(target), len(target_rate), len(ue))
    state, target, target_rate, ue = (
        np.broadcast_to(x, (n, x.shape[1])) for x in (state, target, target_rate, ue)
    )
    e = state - target
    v = lyapunov(e)
    dv = lyapunov_gradient(e)  # rows V′
    f = state @ A_MAT.T
    rho = np.einsum("ni,ni->n", dv, f)
    sigma = dv @ B_MAT  # Gᵀ V′ᵀ
    dv_dt = -np.einsum("ni,ni->n", dv, target_rate)
    mu = rho + gamma * v + dv_dt + np.einsum("ni,ni->n", sigma, ue)
    s = np.einsum("ni,ni->n", sigma, sigma)
    root = np.sqrt(mu**2 + s**2)
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = np.where(mu >= 0, (mu + root) / s, s / (root - mu))
    u = np.where((s > 0)[:, None], ue - (c0 + gain)[:, None] * sigma, ue)
    return u, v, sigma, mu, root
