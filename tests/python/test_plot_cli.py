"""tvset.plot (headless) and the command line (``python -m tvset``) produce their files and
fail with one-line messages."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

import numpy_reference as ref
import tvset

pytest.importorskip("matplotlib")
from tvset import plot  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"
GIF = (b"GIF87a", b"GIF89a")


@pytest.fixture(scope="module")
def paper() -> tvset.Scenario:
    return tvset.Scenario.paper()


@pytest.fixture(scope="module")
def result(paper) -> tvset.SimResult:
    return tvset.simulate(paper, record_every=10)


def run_cli(*args, cwd=None):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run(
        [sys.executable, "-m", "tvset", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=300,
    )


def test_plotting_never_touches_pyplot(result):
    # Figures are plain Figure objects with an Agg canvas: headless by construction.
    ax = plot.phase_portrait(result)
    assert type(ax.figure.canvas).__name__ == "FigureCanvasAgg"


def test_phase_portrait_draws_paths_and_every_ellipse(result, paper):
    ax = plot.phase_portrait(result, paper)
    lines = {line.get_label(): line for line in ax.get_lines()}
    leader = lines["leader"]
    assert leader.get_color() == "black" and leader.get_linestyle() == "-"
    np.testing.assert_array_equal(leader.get_xydata(), result.leader[:, :2])
    for i in range(result.q):
        np.testing.assert_array_equal(lines[f"follower {i}"].get_xydata(), result.states[:, i, :2])
    # Every ellipse is filled (l = 0) and its safety level dashed (l = k), checked in numpy.
    patches = ax.patches
    assert len(patches) == paper.n_obstacles
    dashed = [line for line in ax.get_lines() if line.get_linestyle() == "--"]
    assert len(dashed) == paper.n_obstacles
    for o, patch, line in zip(paper.obstacles, patches, dashed):
        xy = patch.get_xy()
        np.testing.assert_allclose(ref.level(o["center"], o["a"], o["b"], o["phi"], xy), 0.0, atol=1e-9)
        xy = line.get_xydata()
        np.testing.assert_allclose(ref.level(o["center"], o["a"], o["b"], o["phi"], xy), paper.safety_level, atol=1e-9)


def test_ellipse_outline_is_the_level_set(paper):
    for o, e in zip(paper.obstacles, paper.ellipses):
        for k in (0.0, 0.5, 1.0):
            pts = plot.ellipse_outline(o, level=k, n=64)
            assert pts.shape == (64, 2)
            np.testing.assert_allclose(e.level(pts), k, atol=1e-12)


def test_formation_snapshots_connect_leader_and_followers(result, paper):
    ax = plot.formation_snapshots(result, paper, times=[0.0, 20.0, 80.0])
    assert ax.get_title() == "Moving formation at t = 0, 20, 80"
    polygons = [
        line for line in ax.get_lines() if len(line.get_xydata()) == result.q + 2 and line.get_linestyle() == "-"
    ]
    assert len(polygons) == 3
    last = polygons[-1].get_xydata()
    np.testing.assert_array_equal(last[0], result.leader[-1, :2])
    np.testing.assert_array_equal(last[1:-1], result.states[-1, :, :2])
    # The final formation is the desired one (leader + offsets).
    np.testing.assert_allclose(last[1:-1] - last[0], paper.offsets, atol=1e-6)


def test_control_forces(result):
    axes = plot.control_forces(result)
    assert len(axes) == 2
    for k, ax in enumerate(axes):
        lines = [line for line in ax.get_lines() if line.get_label().startswith("follower")]
        assert len(lines) == result.q
        for i, line in enumerate(lines):
            np.testing.assert_array_equal(line.get_xdata(), result.t)
            np.testing.assert_array_equal(line.get_ydata(), result.controls[:, i, k])


def test_draw_into_given_axes(result):
    from matplotlib.figure import Figure

    fig = Figure()
    a, b, c = fig.subplots(3, 1)
    assert plot.phase_portrait(result, ax=a) is a
    assert plot.formation_snapshots(result, ax=b) is b
    fig2 = Figure()
    axes = fig2.subplots(2, 1)
    assert list(plot.control_forces(result, axes=axes)) == list(axes)
    with pytest.raises(ValueError, match="two Axes"):
        plot.control_forces(result, axes=[c])


def test_save_figures_writes_pngs(result, tmp_path):
    paths = plot.save_figures(result, None, tmp_path / "figs")
    assert [p.name for p in paths] == ["phase_portrait.png", "formation.png", "control_forces.png"]
    for p in paths:
        data = p.read_bytes()
        assert data.startswith(PNG) and len(data) > 10_000


def test_animation_writes_a_gif(paper, tmp_path):
    r = tvset.simulate(paper, t_end=6.0, record_every=25)
    gif = plot.animate(r, paper, tmp_path / "sub" / "run.gif", fps=5)
    data = gif.read_bytes()
    assert data.startswith(GIF) and len(data) > 1000
    from PIL import Image

    # (Pillow may merge identical consecutive frames; here every frame differs.)
    with Image.open(gif) as im:
        assert im.n_frames == len(r.t)
    gif2 = plot.animate(r, path=tmp_path / "strided.gif", stride=5, trail=1.0)
    with Image.open(gif2) as im:
        assert 2 <= im.n_frames <= len(range(0, len(r.t), 5)) + 1


def test_animation_frames_do_not_depend_on_the_frames_before(paper, tmp_path):
    """Each frame is drawn on the restored static background (blitting): the first and last
    frames are pixel for pixel the same whether 2 frames or every recorded sample are drawn,
    with a trail window (stale trails from earlier frames would show) and without."""
    import numpy as np
    from PIL import Image

    r = tvset.simulate(paper, t_end=3.0, record_every=20)
    n = len(r.t)
    for trail in (None, 0.5):
        few = plot.animate(r, path=tmp_path / f"few-{trail}.gif", stride=n, trail=trail)
        every = plot.animate(r, path=tmp_path / f"every-{trail}.gif", stride=1, trail=trail)
        with Image.open(few) as a, Image.open(every) as b:
            assert (a.n_frames, b.n_frames) == (2, n)
            for ka, kb in ((0, 0), (1, n - 1)):
                a.seek(ka)
                b.seek(kb)
                pa, pb = np.asarray(a.convert("RGB")), np.asarray(b.convert("RGB"))
                assert pa.shape == pb.shape
                assert np.array_equal(pa, pb), f"trail {trail}: frame {kb} differs in {np.sum(pa != pb)} values"
            b.seek(n // 2)
            assert not np.array_equal(np.asarray(b.convert("RGB")), pb), "the frames do not move"


def test_plot_errors(paper, result):
    empty = tvset.simulate(paper, t_end=1.0, record_every=0)
    with pytest.raises(ValueError, match="record_every"):
        plot.phase_portrait(empty)
    with pytest.raises(TypeError, match="SimResult"):
        plot.phase_portrait("nope")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="times"):
        plot.formation_snapshots(result, times=[])
    with pytest.raises(ValueError, match="stride"):
        plot.animate(result, path="x.gif", stride=0)


def test_plots_refuse_a_scenario_of_another_shape(paper, result, tmp_path):
    # The paper preset's result drawn with the obstacles of a 2-follower, 0-obstacle scenario.
    other = tvset.Scenario.grid(2)
    msg = r"`scenario` = a scenario of 2 followers and 0 obstacles: the scenario of the result \(2 followers, 3 obstacles\)"
    for draw in (plot.phase_portrait, plot.formation_snapshots):
        with pytest.raises(tvset.InvalidParameterError, match=msg):
            draw(result, other)
    with pytest.raises(ValueError, match=msg):
        plot.save_figures(result, other, tmp_path / "figs")
    assert not (tmp_path / "figs").exists(), "nothing is written for a mismatched scenario"


def test_missing_matplotlib_is_a_clear_import_error(tmp_path):
    # A fake "matplotlib" that fails to import, first on sys.path.
    fake = tmp_path / "fake"
    (fake / "matplotlib").mkdir(parents=True)
    (fake / "matplotlib" / "__init__.py").write_text("raise ImportError('no matplotlib here')\n")
    code = (
        "import tvset, tvset.plot as p\n"
        "r = tvset.simulate(tvset.Scenario.paper(), t_end=1.0)\n"
        "try:\n    p.phase_portrait(r)\nexcept ImportError as e:\n    print(e)\n"
    )
    env = dict(os.environ, PYTHONPATH=str(fake))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "tvset[plot]" in out.stdout


# --- the command line -------------------------------------------------------------------------


def test_cli_run_preset_writes_everything(tmp_path):
    out = run_cli(
        "run",
        "--preset",
        "paper",
        "--t-end",
        "12",
        "--record-every",
        "40",
        "--out",
        tmp_path / "paper.npz",
        "--plots",
        tmp_path / "figures",
        "--animation",
        tmp_path / "paper.gif",
        "--fps",
        "10",
    )
    assert out.returncode == 0, out.stderr
    assert out.stderr == ""
    text = out.stdout
    assert "scenario 'paper'" in text and "events (" in text and "minimum level" in text
    assert "final formation error" in text
    for name in ("paper.npz", "figures/phase_portrait.png", "figures/formation.png", "figures/control_forces.png"):
        assert (tmp_path / name).stat().st_size > 0, name
        assert f"wrote {tmp_path / name}" in text
    assert (tmp_path / "paper.gif").read_bytes().startswith(GIF)
    r = tvset.load(tmp_path / "paper.npz")
    assert r.t[-1] == 12.0 and r.scenario == tvset.Scenario.paper()
    assert r == tvset.simulate(tvset.Scenario.paper(), t_end=12.0, record_every=40)


def test_cli_run_file_with_overrides(tmp_path):
    s = tvset.Scenario.paper()
    (tmp_path / "s.toml").write_text(s.to_toml())
    out = run_cli("run", tmp_path / "s.toml", "--t-end", "5", "--dt", "0.02", "--policy", "paper", "--out", tmp_path / "r")
    assert out.returncode == 0, out.stderr
    r = tvset.load(tmp_path / "r.npz")
    assert (r.policy, r.dt, r.t[-1]) == ("paper", 0.02, 5.0)
    assert "policy paper" in out.stdout


def test_cli_as_a_function(tmp_path, capsys):
    from tvset.__main__ import main

    assert main(["run", "--preset", "paper", "--t-end", "1", "--record-every", "0"]) == 0
    assert "nothing recorded" in capsys.readouterr().out
    assert main(["run", "--preset", "paper", "--dt", "-1"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "dt" in err


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["run", "--preset", "paper", "--policy", "bogus"], "policy"),
        (["run", "--preset", "paper", "--dt", "0"], "dt"),
        (["run", "--preset", "paper", "--t-end", "-3"], "t_end"),
        (["run", "--preset", "paper", "--record-every", "-2"], "record_every"),
        (["run", "--preset", "paper", "--record-every", "0", "--plots", "x"], "record-every"),
        (["run", "missing.json"], "missing.json"),
        (["validate", "missing.toml"], "missing.toml"),
    ],
)
def test_cli_bad_input_is_one_line(tmp_path, args, fragment):
    out = run_cli(*args, cwd=tmp_path)
    assert out.returncode == 1, (out.stdout, out.stderr)
    assert out.stderr.count("\n") == 1 and "Traceback" not in out.stderr
    assert out.stderr.startswith("tvset ") and "error:" in out.stderr
    assert fragment in out.stderr


def test_cli_bad_scenario_file_is_one_line(tmp_path):
    d = tvset.Scenario.paper().to_dict()
    d["obstacles"][0]["b"] = -4
    (tmp_path / "bad.json").write_text(__import__("json").dumps(d, indent=2))
    for cmd in ("run", "validate"):
        out = run_cli(cmd, tmp_path / "bad.json")
        assert out.returncode == 1
        assert out.stderr.count("\n") == 1 and "obstacles[0].b" in out.stderr
    (tmp_path / "syntax.json").write_text("{\n  \"leader\": \n")
    out = run_cli("validate", tmp_path / "syntax.json")
    assert out.returncode == 1 and out.stderr.count("\n") == 1 and "line" in out.stderr


def test_cli_validate_ok(tmp_path):
    (tmp_path / "p.json").write_text(tvset.Scenario.paper().to_json())
    out = run_cli("validate", tmp_path / "p.json")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok: 2 followers, 3 obstacles"


def test_cli_usage_errors_exit_2():
    assert run_cli().returncode == 2
    assert run_cli("run").returncode == 2  # neither a file nor --preset
    assert run_cli("run", "f.json", "--preset", "paper").returncode == 2
    assert run_cli("run", "--preset", "nope").returncode == 2
    out = run_cli("--help")
    assert out.returncode == 0 and "run" in out.stdout and "validate" in out.stdout
