"""The paper's figures and an animation, drawn with matplotlib.

Needs the optional extra: ``pip install 'tvset[plot]'`` (matplotlib and pillow). Importing
this module works without it; each function raises an :class:`ImportError` naming the extra.
Figures are created as plain :class:`matplotlib.figure.Figure` objects with an Agg canvas (no
pyplot, no display), so everything works headless; pass ``ax``/``axes`` to draw into your own.

* :func:`phase_portrait` -- Fig. 1: the positions of the leader (black solid) and the
  followers, every avoidance ellipse (solid) with its safety level ``l = k`` (dashed).
* :func:`formation_snapshots` -- Fig. 2: the same portrait with the formation polygon
  (leader and followers connected) at chosen times, converging to the desired shape.
* :func:`control_forces` -- Fig. 3: ``u_x`` and ``u_y`` against time for each follower.
* :func:`animate` -- the run as a GIF.
* :func:`save_figures` -- the three figures as PNG files.

Examples
--------
>>> import os, tempfile
>>> import tvset
>>> from tvset import plot
>>> result = tvset.simulate(tvset.Scenario.paper(), record_every=10)
>>> ax = plot.phase_portrait(result)
>>> paths = plot.save_figures(result, None, tempfile.mkdtemp())
>>> [p.name for p in paths]
['phase_portrait.png', 'formation.png', 'control_forces.png']
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, List, Optional, Sequence, Tuple, Union

import numpy as np

from ._errors import InvalidParameterError
from ._result import SimResult
from ._tvset import Scenario

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["phase_portrait", "formation_snapshots", "control_forces", "animate", "save_figures"]

_EXTRA_HINT = "tvset.plot needs matplotlib and pillow: install them with pip install 'tvset[plot]'"
_LEADER_COLOR = "black"
_OBSTACLE_FACE = "#d9d9d9"
_OBSTACLE_EDGE = "#555555"

PathLike = Union[str, "os.PathLike[str]"]


def _matplotlib() -> Any:
    try:
        import matplotlib
        import matplotlib.figure  # noqa: F401
        from matplotlib.backends import backend_agg  # noqa: F401
    except ImportError as err:  # pragma: no cover - exercised only without the extra
        raise ImportError(f"{_EXTRA_HINT} ({err})") from err
    return matplotlib


def _new_figure(figsize: Tuple[float, float], nrows: int = 1, sharex: bool = False) -> Tuple["Figure", Any]:
    _matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, 1, sharex=sharex)
    return fig, axes


def _check_result(result: Any) -> SimResult:
    if not isinstance(result, SimResult):
        raise TypeError(f"result must be a tvset.SimResult, got {type(result).__name__}")
    if len(result.t) == 0:
        raise ValueError("result has no recorded samples (it was simulated with record_every=0)")
    return result


def _scenario(result: SimResult, scenario: Optional[Scenario]) -> Optional[Scenario]:
    if scenario is not None and not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a tvset.Scenario or None, got {type(scenario).__name__}")
    if scenario is not None and (scenario.n_followers, scenario.n_obstacles) != (result.q, result.m):
        # Obstacles or offsets of another scenario would be drawn against these trajectories.
        raise InvalidParameterError(
            f"invalid parameter `scenario` = a scenario of {scenario.n_followers} followers and "
            f"{scenario.n_obstacles} obstacles: the scenario of the result ({result.q} followers, "
            f"{result.m} obstacles), or None for result.scenario"
        )
    return scenario if scenario is not None else result.scenario


def _follower_color(i: int) -> str:
    return f"C{i % 10}"


def ellipse_outline(obstacle: dict, level: float = 0.0, n: int = 200) -> np.ndarray:
    """Points on the level set ``l = level`` of an obstacle's ellipse (eq 14).

    Parameters
    ----------
    obstacle : dict
        One of :attr:`Scenario.obstacles` (keys ``center``, ``a``, ``b``, ``phi``).
    level : float, optional
        The level ``l > -1`` (0: the ellipse itself; ``k``: the safety level).
    n : int, optional
        Number of points (the curve is closed: the last equals the first).

    Returns
    -------
    numpy.ndarray of shape (n, 2)

    Examples
    --------
    >>> import numpy as np
    >>> import tvset
    >>> from tvset.plot import ellipse_outline
    >>> s = tvset.Scenario.paper()
    >>> pts = ellipse_outline(s.obstacles[0], level=1.0)
    >>> bool(np.allclose(s.ellipses[0].level(pts), 1.0))
    True
    """
    scale = np.sqrt(1.0 + level)
    s = np.linspace(0.0, 2.0 * np.pi, n)
    c = np.asarray(obstacle["center"], dtype=float)
    phi = float(obstacle["phi"])
    major = np.array([np.cos(phi), np.sin(phi)])
    minor = np.array([-np.sin(phi), np.cos(phi)])
    a, b = float(obstacle["a"]) * scale, float(obstacle["b"]) * scale
    return c + np.outer(a * np.cos(s), major) + np.outer(b * np.sin(s), minor)


def _draw_obstacles(ax: "Axes", scenario: Optional[Scenario], label: bool = True) -> None:
    if scenario is None:
        return
    k = scenario.safety_level
    for j, o in enumerate(scenario.obstacles):
        inner = ellipse_outline(o)
        ax.fill(
            inner[:, 0],
            inner[:, 1],
            facecolor=_OBSTACLE_FACE,
            edgecolor=_OBSTACLE_EDGE,
            linewidth=1.2,
            zorder=1,
            label="avoidance ellipse (l = 0)" if (label and j == 0) else None,
        )
        outer = ellipse_outline(o, level=k)
        ax.plot(
            outer[:, 0],
            outer[:, 1],
            linestyle="--",
            color=_OBSTACLE_EDGE,
            linewidth=0.9,
            zorder=1,
            label=f"safety level (l = {k:g})" if (label and j == 0) else None,
        )
        top = int(np.argmax(outer[:, 1]))
        ax.annotate(
            f"obstacle {j}",
            xy=(outer[top, 0], outer[top, 1]),
            xytext=(0, 3),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize=7,
            color="#333333",
            zorder=2,
        )


def _draw_paths(ax: "Axes", result: SimResult, alpha: float = 1.0, markers: bool = True) -> None:
    lead = result.leader
    ax.plot(lead[:, 0], lead[:, 1], color=_LEADER_COLOR, linewidth=1.6, alpha=alpha, label="leader", zorder=3)
    if markers:
        ax.plot(lead[0, 0], lead[0, 1], "o", color=_LEADER_COLOR, markersize=6, zorder=5)
    for i in range(result.q):
        xy = result.states[:, i, :2]
        color = _follower_color(i)
        ax.plot(xy[:, 0], xy[:, 1], color=color, linewidth=1.3, alpha=alpha, label=f"follower {i}", zorder=3)
        if markers:
            ax.plot(xy[0, 0], xy[0, 1], "o", color=color, markersize=6, zorder=5)
    if markers:
        # One legend entry for the start markers.
        ax.plot([], [], "o", color="gray", markersize=6, label="start (t = 0)")


def _plane_figsize(result: SimResult, scenario: Optional[Scenario], width: float = 11.0) -> Tuple[float, float]:
    """A figure size whose aspect fits the data drawn at equal axis scales."""
    pts = [result.leader[:, :2], result.states[:, :, :2].reshape(-1, 2)]
    if scenario is not None:
        pts += [ellipse_outline(o, scenario.safety_level, 32) for o in scenario.obstacles]
    xy = np.vstack(pts)
    span = np.maximum(xy.max(axis=0) - xy.min(axis=0), 1e-9)
    height = width * float(span[1] / span[0]) + 1.5
    return width, float(np.clip(height, 3.5, 9.0))


def _finish_plane(ax: "Axes", title: str) -> None:
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.grid(True, linewidth=0.4, alpha=0.6)
    ax.set_title(title)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=4, fontsize=7, frameon=False)


def phase_portrait(result: SimResult, scenario: Optional[Scenario] = None, ax: Optional["Axes"] = None) -> "Axes":
    """The paper's Fig. 1: the position phase portrait of the leader and the followers.

    The leader's recorded reference is a black solid line, each follower a coloured line;
    circles mark the starting positions. Every obstacle's avoidance ellipse ``l = 0`` is drawn
    filled, its safety level ``l = k`` dashed.

    Parameters
    ----------
    result : SimResult
        A recorded run (``record_every >= 1``).
    scenario : Scenario, optional
        For the obstacles; default ``result.scenario``. One of another shape (other numbers of
        followers or obstacles than the result's) raises ``InvalidParameterError``.
    ax : matplotlib.axes.Axes, optional
        Where to draw; default a new figure.

    Returns
    -------
    matplotlib.axes.Axes

    Raises
    ------
    ImportError
        Without matplotlib (``pip install 'tvset[plot]'``).
    ValueError
        If nothing was recorded.

    Examples
    --------
    >>> import tvset
    >>> from tvset.plot import phase_portrait
    >>> ax = phase_portrait(tvset.simulate(tvset.Scenario.paper(), record_every=10))
    >>> ax.get_title()
    'Position phase portrait (policy guarded)'
    """
    result = _check_result(result)
    scenario = _scenario(result, scenario)
    if ax is None:
        _, ax = _new_figure(_plane_figsize(result, scenario))
    _draw_obstacles(ax, scenario)
    _draw_paths(ax, result)
    _finish_plane(ax, f"Position phase portrait (policy {result.policy})")
    return ax


def _snapshot_indices(result: SimResult, times: Optional[Sequence[float]]) -> np.ndarray:
    t = result.t
    wanted = np.linspace(t[0], t[-1], 9) if times is None else np.asarray(times, dtype=float).reshape(-1)
    if wanted.size == 0 or not np.all(np.isfinite(wanted)):
        raise ValueError("times must be a non-empty sequence of finite times")
    idx = np.clip(np.searchsorted(t, wanted), 0, len(t) - 1)
    # The nearest recorded time (searchsorted gives the one at or after).
    before = np.clip(idx - 1, 0, len(t) - 1)
    idx = np.where(np.abs(t[before] - wanted) <= np.abs(t[idx] - wanted), before, idx)
    return np.unique(idx)


def formation_snapshots(
    result: SimResult,
    scenario: Optional[Scenario] = None,
    times: Optional[Sequence[float]] = None,
    ax: Optional["Axes"] = None,
) -> "Axes":
    """The paper's Fig. 2: the moving formation at chosen times, converging to its shape.

    The paths are drawn faintly; at each chosen time the leader and the followers are
    connected into the formation polygon (leader, follower 1, ..., follower q, leader), coloured
    from early (light) to late (dark). The desired formation (the leader plus the offsets of
    eq 28) is drawn dashed at the last chosen time.

    Parameters
    ----------
    result : SimResult
        A recorded run.
    scenario : Scenario, optional
        For the obstacles and the desired offsets; default ``result.scenario``. One of another
        shape (other numbers of followers or obstacles than the result's) raises
        ``InvalidParameterError``.
    times : sequence of float, optional
        The snapshot times (each snapped to the nearest recorded time); default nine evenly
        spaced times from the first to the last recorded one.
    ax : matplotlib.axes.Axes, optional
        Where to draw; default a new figure.

    Returns
    -------
    matplotlib.axes.Axes

    Examples
    --------
    >>> import tvset
    >>> from tvset.plot import formation_snapshots
    >>> r = tvset.simulate(tvset.Scenario.paper(), record_every=10)
    >>> ax = formation_snapshots(r, times=[0, 10, 40, 80])
    >>> ax.get_title()
    'Moving formation at t = 0, 10, 40, 80'
    """
    result = _check_result(result)
    scenario = _scenario(result, scenario)
    _matplotlib()
    from matplotlib import colormaps

    if ax is None:
        _, ax = _new_figure(_plane_figsize(result, scenario))
    idx = _snapshot_indices(result, times)
    _draw_obstacles(ax, scenario)
    _draw_paths(ax, result, alpha=0.35, markers=False)
    cmap = colormaps["viridis_r"]
    for rank, n in enumerate(idx):
        shade = cmap(0.15 + 0.8 * rank / max(len(idx) - 1, 1))
        lead = result.leader[n, :2]
        pts = np.vstack([lead, result.states[n, :, :2], lead])
        ax.plot(pts[:, 0], pts[:, 1], "-", color=shade, linewidth=1.4, zorder=4)
        ax.plot(lead[0], lead[1], "s", color=_LEADER_COLOR, markersize=4.5, zorder=6)
        for i in range(result.q):
            p = result.states[n, i, :2]
            ax.plot(p[0], p[1], "o", color=_follower_color(i), markersize=4.5, markeredgecolor="k", markeredgewidth=0.4, zorder=6)
        ax.annotate(
            f"t = {result.t[n]:g}",
            xy=(lead[0], lead[1]),
            xytext=(0, -12),
            textcoords="offset points",
            ha="center",
            fontsize=7,
            color=shade,
            zorder=6,
        )
    if scenario is not None and scenario.n_followers == result.q:
        n = idx[-1]
        lead = result.leader[n, :2]
        desired = np.vstack([lead, lead + scenario.offsets, lead])
        ax.plot(desired[:, 0], desired[:, 1], ":", color="crimson", linewidth=1.2, zorder=5, label="desired formation")
    ax.plot([], [], "s", color=_LEADER_COLOR, markersize=4.5, label="leader at snapshot")
    ax.plot([], [], "-", color=cmap(0.55), label="formation polygon")
    times_text = ", ".join(f"{result.t[n]:g}" for n in idx)
    _finish_plane(ax, f"Moving formation at t = {times_text}")
    return ax


def control_forces(result: SimResult, axes: Optional[Sequence["Axes"]] = None) -> Any:
    """The paper's Fig. 3: the control forces ``u_x`` and ``u_y`` against time.

    One line per follower; the intervals a follower spends avoiding an obstacle (any mode other
    than nominal) are lightly shaded in its colour.

    Parameters
    ----------
    result : SimResult
        A recorded run.
    axes : sequence of two matplotlib.axes.Axes, optional
        Where to draw ``u_x`` and ``u_y``; default a new figure with two rows.

    Returns
    -------
    numpy.ndarray of two matplotlib.axes.Axes

    Examples
    --------
    >>> import tvset
    >>> from tvset.plot import control_forces
    >>> axes = control_forces(tvset.simulate(tvset.Scenario.paper(), record_every=10))
    >>> [ax.get_ylabel() for ax in axes]
    ['$u_x$', '$u_y$']
    """
    result = _check_result(result)
    if axes is None:
        _, axes = _new_figure((9.0, 5.5), nrows=2, sharex=True)
    pair = np.asarray(axes, dtype=object).reshape(-1)
    if pair.size != 2:
        raise ValueError(f"axes must hold two Axes (u_x, u_y), got {pair.size}")
    t = result.t
    for k, (ax, name) in enumerate(zip(pair, ("x", "y"))):
        for i in range(result.q):
            color = _follower_color(i)
            ax.plot(t, result.controls[:, i, k], color=color, linewidth=1.1, label=f"follower {i}")
            avoiding = result.modes[:, i + 1] != 0
            if avoiding.any():
                ax.fill_between(
                    t,
                    0,
                    1,
                    where=avoiding,
                    color=color,
                    alpha=0.10,
                    linewidth=0,
                    transform=ax.get_xaxis_transform(),
                    label=f"follower {i} avoiding" if k == 0 else None,
                )
        ax.axhline(0.0, color="gray", linewidth=0.6)
        ax.set_ylabel(f"$u_{name}$")
        ax.grid(True, linewidth=0.4, alpha=0.6)
    pair[0].set_title("Control forces in the horizontal and vertical directions")
    pair[0].legend(loc="upper right", fontsize=7, ncol=2)
    pair[-1].set_xlabel("t")
    return pair


def animate(
    result: SimResult,
    scenario: Optional[Scenario] = None,
    path: PathLike = "tvset.gif",
    fps: int = 20,
    stride: Optional[int] = None,
    trail: Optional[float] = None,
    dpi: int = 80,
) -> Path:
    """Writes the run as an animated GIF (rendered with matplotlib, written with Pillow, as
    matplotlib's ``PillowWriter`` does).

    Each frame shows the obstacles, the paths so far (or the last ``trail`` seconds), the
    vehicles and the formation polygon.

    Parameters
    ----------
    result : SimResult
        A recorded run.
    scenario : Scenario, optional
        For the obstacles; default ``result.scenario``. One of another shape (other numbers of
        followers or obstacles than the result's) raises ``InvalidParameterError``.
    path : str or os.PathLike
        The GIF to write.
    fps : int, optional
        Frames per second of the GIF.
    stride : int, optional
        Use every ``stride``-th recorded sample as a frame; default so that there are at
        most 200 frames.
    trail : float, optional
        Length of the drawn trails in seconds; default the whole history.
    dpi : int, optional
        Resolution.

    Returns
    -------
    pathlib.Path
        The file written.

    Examples
    --------
    >>> import os, tempfile
    >>> import tvset
    >>> from tvset.plot import animate
    >>> r = tvset.simulate(tvset.Scenario.paper(), t_end=4.0, record_every=20)
    >>> gif = animate(r, path=os.path.join(tempfile.mkdtemp(), "run.gif"), fps=5)
    >>> gif.stat().st_size > 0
    True
    """
    result = _check_result(result)
    scenario = _scenario(result, scenario)
    if fps <= 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    n = len(result.t)
    if stride is None:
        stride = max(1, -(-n // 200))
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    frames = list(range(0, n, stride))
    if frames[-1] != n - 1:
        frames.append(n - 1)
    fig, ax = _new_figure(_plane_figsize(result, scenario, width=8.0))
    _draw_obstacles(ax, scenario, label=False)
    everything = np.vstack([result.leader[:, :2], result.states[:, :, :2].reshape(-1, 2)])
    lo, hi = everything.min(axis=0), everything.max(axis=0)
    pad = 0.05 * (hi - lo).max() + 1.0
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.grid(True, linewidth=0.4, alpha=0.6)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    (lead_trail,) = ax.plot([], [], color=_LEADER_COLOR, linewidth=1.4)
    (lead_dot,) = ax.plot([], [], "s", color=_LEADER_COLOR, markersize=6)
    trails = [ax.plot([], [], color=_follower_color(i), linewidth=1.1)[0] for i in range(result.q)]
    dots = [
        ax.plot([], [], "o", color=_follower_color(i), markersize=6, markeredgecolor="k", markeredgewidth=0.5)[0]
        for i in range(result.q)
    ]
    (polygon,) = ax.plot([], [], "-", color="gray", linewidth=0.9)
    label = ax.set_title("")
    window: Optional[int] = None
    if trail is not None and n > 1:
        window = max(1, int(round(trail / float(result.t[1] - result.t[0]))))

    def draw(k: int) -> List[Any]:
        start = 0 if window is None else max(0, k - window)
        lead = result.leader[start : k + 1, :2]
        lead_trail.set_data(lead[:, 0], lead[:, 1])
        lead_dot.set_data([lead[-1, 0]], [lead[-1, 1]])
        for i in range(result.q):
            xy = result.states[start : k + 1, i, :2]
            trails[i].set_data(xy[:, 0], xy[:, 1])
            dots[i].set_data([xy[-1, 0]], [xy[-1, 1]])
        pts = np.vstack([result.leader[k, :2], result.states[k, :, :2], result.leader[k, :2]])
        polygon.set_data(pts[:, 0], pts[:, 1])
        modes = ", ".join(
            f"{'L' if v == 0 else v - 1}:{_short_mode(int(c))}" for v, c in enumerate(result.modes[k])
        )
        label.set_text(f"t = {result.t[k]:6.2f}   modes (L = leader, i = follower i) {modes}")
        # (In the order a full render draws them: lines by creation, then the title.)
        return [lead_trail, lead_dot, *trails, *dots, polygon, label]

    # Lay the figure out once, on the last frame (the widest title), then freeze the layout:
    # re-running the layout engine for every frame would dominate the cost. The static part
    # (axes, grid, obstacles) is rendered once; each frame restores it and draws only the
    # moving artists (blitting), and the frames go to Pillow directly. Before, every frame
    # was a full figure render through ``PillowWriter`` (the paper preset's 197 frames: ~50 s).
    # The frames share one palette, that of the last frame (every colour is in it: the whole
    # trails), so each frame is mapped to it rather than quantized on its own (30 ms a frame).
    from PIL import Image

    def rgb() -> "Image.Image":
        return Image.fromarray(np.asarray(canvas.buffer_rgba())[:, :, :3].copy())

    canvas = fig.canvas
    fig.set_dpi(dpi)
    moving = draw(frames[-1])
    canvas.draw()
    fig.set_layout_engine("none")
    palette = rgb().quantize(colors=255)
    for a in moving:
        a.set_animated(True)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    images = []
    for k in frames:
        canvas.restore_region(background)
        for a in draw(k):
            fig.draw_artist(a)
        images.append(rgb().quantize(palette=palette, dither=0))  # 0: no dithering (Pillow >= 9)
    target = Path(os.fspath(path))
    target.parent.mkdir(parents=True, exist_ok=True)
    # As ``PillowWriter`` does: ``1000/fps`` ms a frame, looping; the format from the file's
    # extension (a GIF for ``.gif`` or none).
    fmt = "GIF" if target.suffix.lower() in ("", ".gif") else None
    images[0].save(target, format=fmt, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return target


def _short_mode(code: int) -> str:
    return ("nominal", "in", "cycle", "out")[code] if 0 <= code < 4 else str(code)


def save_figures(
    result: SimResult,
    scenario: Optional[Scenario],
    directory: PathLike,
    dpi: int = 150,
    times: Optional[Sequence[float]] = None,
) -> List[Path]:
    """Writes the paper's three figures as PNG files into ``directory`` (created if needed).

    Parameters
    ----------
    result : SimResult
        A recorded run.
    scenario : Scenario or None
        For the obstacles; ``None`` uses ``result.scenario``. One of another shape raises
        ``InvalidParameterError`` before anything is written.
    directory : str or os.PathLike
        Where to write ``phase_portrait.png``, ``formation.png`` and ``control_forces.png``.
    dpi : int, optional
        Resolution.
    times : sequence of float, optional
        The snapshot times of :func:`formation_snapshots`.

    Returns
    -------
    list of pathlib.Path
        The files written, in the order of the paper's figures.

    Examples
    --------
    >>> import tempfile
    >>> import tvset
    >>> from tvset.plot import save_figures
    >>> r = tvset.simulate(tvset.Scenario.paper(), record_every=10)
    >>> [p.stat().st_size > 0 for p in save_figures(r, None, tempfile.mkdtemp())]
    [True, True, True]
    """
    result = _check_result(result)
    _scenario(result, scenario)  # (checked before anything is written)
    out = Path(os.fspath(directory))
    out.mkdir(parents=True, exist_ok=True)
    written = []
    figures = [
        ("phase_portrait.png", lambda: phase_portrait(result, scenario).figure),
        ("formation.png", lambda: formation_snapshots(result, scenario, times=times).figure),
        ("control_forces.png", lambda: control_forces(result)[0].figure),
    ]
    for name, make in figures:
        fig = make()
        target = out / name
        fig.savefig(target, dpi=dpi)
        written.append(target)
    return written
