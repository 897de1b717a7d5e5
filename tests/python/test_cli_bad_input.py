"""``python -m tvset run/validate/fit`` with malformed, missing, binary, huge and bad-CSV files:
exit status 1 with exactly one line on stderr naming the file and the field (or the CSV line),
never a traceback; usage errors exit with status 2 (argparse)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

import tvset


def run_cli(*args, cwd=None):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run(
        [sys.executable, "-m", "tvset", *map(str, args)], capture_output=True, text=True, cwd=cwd, env=env, timeout=300
    )


def assert_one_line_error(out, command: str, *fragments: str) -> None:
    assert out.returncode == 1, (out.returncode, out.stdout, out.stderr)
    assert "Traceback" not in out.stderr, out.stderr
    lines = out.stderr.splitlines()
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith(f"tvset {command}: error: "), lines[0]
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    assert len(lines[0]) < 600, "the message stays short (no echo of a huge input line)"


def _paper_dict():
    return tvset.Scenario.paper().to_dict()


SCENARIO_FILES = {
    # name: (file name, content (str or bytes), fragments the message must contain)
    "syntax": ("syntax.json", '{\n  "leader": \n', ["syntax.json", "line"]),
    "bad field": (
        "field.json",
        json.dumps({**_paper_dict(), "controller": {"gamma": "fast", "c0": 0.2}}),
        ["field.json", "controller.gamma"],
    ),
    "unknown field": ("unknown.json", json.dumps({**_paper_dict(), "speed": 3}), ["unknown.json", "speed"]),
    "wrong length": (
        "len.json",
        json.dumps({**_paper_dict(), "followers": [{"offset": [1.0], "initial_state": [0, 0, 0, 0]}]}),
        ["len.json", "followers[0].offset"],
    ),
    "empty": ("empty.json", "", ["empty.json"]),
    "binary": ("binary.json", b"\x89PNG\r\n\x1a\n\x00\xff", ["binary.json", "UTF-8"]),
    "toml field": (
        "bad.toml",
        tvset.Scenario.paper().to_toml().replace("gamma = 0.2", "gamma = 'x'"),
        ["bad.toml", "controller.gamma"],
    ),
    "toml syntax on a huge line": ("long.toml", "a = [" + "1," * 50_000, ["long.toml", "line 1"]),
    "inside obstacle": (
        "inside.json",
        json.dumps(
            {**_paper_dict(), "followers": [{"offset": [-5, 7], "initial_state": [-15.0, 0.0, 0.0, 0.0]}]}
        ),
        ["inside.json", "obstacle 0"],
    ),
}


@pytest.mark.parametrize("command", ["run", "validate"])
@pytest.mark.parametrize("case", sorted(SCENARIO_FILES))
def test_bad_scenario_files(tmp_path, command, case):
    """Every malformed scenario file: exit 1, one line naming the file and the field."""
    name, content, fragments = SCENARIO_FILES[case]
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    assert_one_line_error(run_cli(command, path), command, *fragments)


@pytest.mark.parametrize("command", ["run", "validate"])
def test_missing_directory_and_device_files(tmp_path, command):
    """A missing file, a directory and an endless device (/dev/zero, refused after 64 MiB):
    exit 1, one line naming the path."""
    assert_one_line_error(run_cli(command, tmp_path / "missing.json"), command, "missing.json")
    assert_one_line_error(run_cli(command, tmp_path), command, str(tmp_path), "directory")
    if os.path.exists("/dev/zero"):
        assert_one_line_error(run_cli(command, "/dev/zero"), command, "/dev/zero", "MiB")


CSV_FILES = {
    "not a number": ("0,0\n1,0\nfoo,1\n", ["line 3", "field 1", "foo"]),
    "three columns": ("0,0\n1,0,5\n0,1\n", ["line 2", "2 columns"]),
    "one column": ("0\n1\n2\n", ["line 1", "2 columns"]),
    "nan": ("0,0\n1,nan\n0,1\n", ["line 2", "field 2", "finite"]),
    "inf": ("0,0\n1,0\n-inf,1\n", ["line 3", "field 1", "finite"]),
    "empty": ("", ["no points"]),
    "header only": ("x,y\n", ["no points"]),
    "collinear": ("0,0\n1,1\n2,2\n3,3\n", ["points"]),
    "too few": ("0,0\n1,1\n", ["points"]),
    "binary": (b"\xff\xfe\x00\x01", ["UTF-8"]),
    "semicolons": ("0;0\n1;0\n0;1\n", ["line 2", "field 1"]),
}


@pytest.mark.parametrize("case", sorted(CSV_FILES))
def test_bad_csv_for_fit(tmp_path, case):
    """Every bad CSV of points: exit 1, one line naming the file (and the line and field of a
    bad row), nothing on stdout."""
    content, fragments = CSV_FILES[case]
    path = tmp_path / "points.csv"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    out = run_cli("fit", path)
    assert_one_line_error(out, "fit", "points.csv", *fragments)
    assert out.stdout == ""


def test_fit_missing_directory_and_device(tmp_path):
    assert_one_line_error(run_cli("fit", tmp_path / "nope.csv"), "fit", "nope.csv")
    assert_one_line_error(run_cli("fit", tmp_path), "fit", str(tmp_path))
    if os.path.exists("/dev/zero"):
        assert_one_line_error(run_cli("fit", "/dev/zero"), "fit", "/dev/zero", "MiB")


def test_bad_option_values_are_one_line_errors(tmp_path):
    """Values that parse but are out of domain: exit 1, one line naming the option."""
    assert_one_line_error(run_cli("run", "--preset", "paper", "--t-end", "nan"), "run", "t_end")
    assert_one_line_error(run_cli("run", "--preset", "paper", "--t-end", "1e9", "--dt", "1e-3"), "run", "too large")
    assert_one_line_error(run_cli("run", "--preset", "paper", "--record-every", str(10**30)), "run", "record_every")
    # Writing into a path whose parent is a file.
    blocker = tmp_path / "file"
    blocker.write_text("x")
    out = run_cli("run", "--preset", "paper", "--t-end", "0.1", "--out", blocker / "r.npz")
    assert out.returncode == 1 and "Traceback" not in out.stderr and len(out.stderr.splitlines()) == 1
    assert "file" in out.stderr
    pts = tmp_path / "p.csv"
    pts.write_text("0,0\n1,0\n0,1\n")
    assert_one_line_error(run_cli("fit", pts, "--margin", "-1"), "fit", "margin")
    assert_one_line_error(run_cli("fit", pts, "--margin", "inf"), "fit", "margin")
    assert_one_line_error(run_cli("fit", pts, "--json", "--omega", "nan"), "fit", "omega")


def test_a_bad_fps_is_refused_before_the_run(tmp_path):
    out = run_cli("run", "--preset", "paper", "--animation", tmp_path / "x.gif", "--fps", "0")
    assert_one_line_error(out, "run", "--fps must be > 0, got 0")
    assert out.stdout == "" and not (tmp_path / "x.gif").exists()


def test_a_reader_that_stops_early_ends_the_output_silently(tmp_path):
    # `tvset run ... | head -1`: the reader gone (here before the summary is written, so that
    # the write surely fails), the output is dropped with no error message and status 141, and
    # the file asked for is still written.
    env = dict(os.environ, MPLBACKEND="Agg")
    out = tmp_path / "r.npz"
    with subprocess.Popen(
        [sys.executable, "-m", "tvset", "run", "--preset", "paper", "--record-every", "0", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    ) as p:
        assert p.stdout is not None and p.stderr is not None
        p.stdout.close()
        err = p.stderr.read()
        code = p.wait(timeout=300)
    assert code == 141 and err == b"", (code, err)
    assert tvset.load(out).q == 2


@pytest.mark.parametrize(
    "args",
    [
        [],
        ["bogus"],
        ["run"],
        ["run", "--preset", "paper", "--dt", "abc"],
        ["run", "--preset", "paper", "--record-every", "1.5"],
        ["run", "--preset", "paper", "--fps", "x"],
        ["run", "--preset", "paper", "--unknown"],
        ["validate"],
        ["validate", "a.json", "b.json"],
        ["fit"],
        ["fit", "p.csv", "--omega", "fast"],
    ],
    ids=lambda a: " ".join(a) or "(none)",
)
def test_usage_errors_exit_2(args):
    """argparse usage errors: exit status 2, a usage message, no traceback."""
    out = run_cli(*args)
    assert out.returncode == 2, (out.returncode, out.stderr)
    assert "usage:" in out.stderr and "Traceback" not in out.stderr
