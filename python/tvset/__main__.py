"""The command line: ``python -m tvset`` (or the ``tvset`` console script).

``tvset run FILE | --preset paper`` simulates a scenario and prints a summary (events,
minimum levels per vehicle and obstacle, final formation error); ``--out``, ``--plots`` and
``--animation`` write the result, the paper's figures and a GIF. ``tvset validate FILE`` checks
a scenario file. ``tvset fit POINTS.csv`` prints the minimum-area ellipse enclosing the points
(``--margin`` grows the obstacle first, ``--json`` prints an obstacle entry). Bad input ends
with exit status 1 and a one-line message on stderr naming the file and the field (or the
line of a CSV file), never a traceback; usage errors (unknown options, a non-number for a
numeric option) with status 2 (argparse); a reader of the output that goes away (``| head
-1``) with status 141, silently, the rest of the output dropped and the files still written.

Each subcommand is one ``_add_<name>`` function registering its parser and a handler; add a
new one to ``_COMMANDS``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, List, Optional, Sequence

if TYPE_CHECKING:  # pragma: no cover
    from ._tvset import Scenario

PRESETS = ("paper",)

Handler = Callable[[argparse.Namespace], int]

# Whether standard output's reader went away (`tvset run ... | head -1`): the rest of the
# output is dropped, the command goes on (it may still have files to write) and exits with 141.
_stdout_closed = False


def _say(text: str) -> None:
    """Prints ``text`` (and flushes it) unless standard output's reader has gone; then drops
    it and the rest of the output, silently (the command's status is then 141)."""
    global _stdout_closed
    if _stdout_closed:
        return
    try:
        print(text)
        sys.stdout.flush()
    except BrokenPipeError:
        _stdout_closed = True
        # (Python would flush the buffered rest again at exit, and fail again.)
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


def _scenario_from(args: argparse.Namespace) -> "Scenario":
    from ._tvset import Scenario

    if args.preset is not None:
        return Scenario.paper()
    return Scenario.load(args.file)


def _run(args: argparse.Namespace) -> int:
    from . import simulate

    scenario = _scenario_from(args)
    record_every = args.record_every
    wants_samples = args.plots is not None or args.animation is not None
    if record_every == 0 and wants_samples:
        raise ValueError("--plots and --animation need recorded samples: use --record-every >= 1")
    # (Checked before the run, not after it.)
    if args.animation is not None and args.fps <= 0:
        raise ValueError(f"--fps must be > 0, got {args.fps}")
    result = simulate(
        scenario,
        t_end=args.t_end,
        dt=args.dt,
        policy=args.policy,
        record_every=record_every,
        parallel=args.parallel,
    )
    _say(result.summary())
    written: List[Path] = []
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        written.append(result.save(args.out))
    if wants_samples:
        from . import plot

        if args.plots is not None:
            written.extend(plot.save_figures(result, scenario, args.plots))
        if args.animation is not None:
            written.append(plot.animate(result, scenario, args.animation, fps=args.fps))
    if written:
        _say("")
        for path in written:
            _say(f"wrote {path}")
    return 0


def _validate(args: argparse.Namespace) -> int:
    from . import Scenario

    s = Scenario.load(args.file)  # errors name the file and the field
    s.validate()
    _say(f"ok: {s.n_followers} followers, {s.n_obstacles} obstacles")
    return 0


# The largest CSV of points `fit` reads (64 MiB); anything larger (``/dev/zero``) is refused.
MAX_CSV_BYTES = 64 << 20


def _read_points(path: str) -> Any:
    """The ``(N, 2)`` points of a CSV file of ``x,y`` rows (a non-numeric first line is a
    header). Every error is a ``ValueError`` or ``OSError`` whose message names the file and,
    for a bad row, the line and the field."""
    import math

    import numpy as np

    with open(path, "rb") as f:
        raw = f.read(MAX_CSV_BYTES + 1)
    if len(raw) > MAX_CSV_BYTES:
        raise ValueError(f"{path}: larger than {MAX_CSV_BYTES >> 20} MiB, not a CSV file of points")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ValueError(f"{path}: not UTF-8 text (invalid byte at offset {err.start})") from None
    rows: List[List[float]] = []
    first = True
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        fields = [field.strip() for field in line.split(",")]
        values: List[float] = []
        for col, field in enumerate(fields, start=1):
            try:
                values.append(float(field))
            except ValueError:
                if first:
                    break  # a header such as "x,y"
                raise ValueError(
                    f"{path}: line {lineno}, field {col}: {field!r:.40} is not a number (expected rows of x,y)"
                ) from None
        else:
            if len(values) != 2:
                raise ValueError(f"{path}: line {lineno}: expected 2 columns (x,y), got {len(values)}")
            bad = [(c, v) for c, v in enumerate(values, start=1) if not math.isfinite(v)]
            if bad:
                col, v = bad[0]
                raise ValueError(f"{path}: line {lineno}, field {col}: {v!r} is not a finite number")
            rows.append(values)
        first = False
    if not rows:
        raise ValueError(f"{path}: no points (expected rows of x,y)")
    return np.array(rows, dtype=np.float64)


def _fit(args: argparse.Namespace) -> int:
    from ._tvset import Ellipse

    import math

    if args.json and not (math.isfinite(args.omega) and args.omega != 0.0):
        raise ValueError(f"--omega must be finite and non-zero, got {args.omega!r}")
    points = _read_points(args.file)
    try:
        e = Ellipse.enclosing(points, margin=args.margin, min_half_width=args.min_half_width)
    except ValueError as err:  # the points cannot be enclosed (collinear, too few): name the file
        raise type(err)(f"{args.file}: {err}") from err
    cx, cy = (float(v) for v in e.center)
    if args.json:
        entry = {"center": [cx, cy], "a": e.a, "b": e.b, "phi": e.phi, "omega": args.omega}
        _say(json.dumps(entry))
    else:
        _say(f"center: [{cx!r}, {cy!r}]")
        _say(f"a:      {e.a!r}")
        _say(f"b:      {e.b!r}")
        _say(f"phi:    {e.phi!r}")
        _say(f"area:   {e.area!r}")
    return 0


def _add_run(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    p = sub.add_parser(
        "run",
        help="simulate a scenario file or a preset",
        description="Simulate a scenario (a JSON or TOML file, or --preset paper) and print a summary.",
    )
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("file", nargs="?", help="scenario file (.json or .toml)")
    source.add_argument("--preset", choices=PRESETS, help="a built-in scenario instead of a file")
    p.add_argument("--t-end", type=float, help="end time (default: the scenario's simulation.t_end)")
    p.add_argument("--dt", type=float, help="step (default: the scenario's simulation.dt)")
    p.add_argument("--policy", help="supervisor rules: guarded or paper (default: the scenario's)")
    p.add_argument("--record-every", type=int, help="record every N-th step (0: nothing; default: the scenario's)")
    p.add_argument("--parallel", action="store_true", help="step the followers in parallel")
    p.add_argument("--out", type=Path, help="write the result to this .npz file")
    p.add_argument("--plots", type=Path, metavar="DIR", help="write the paper's figures (PNG) into DIR")
    p.add_argument("--animation", type=Path, metavar="FILE.gif", help="write an animated GIF")
    p.add_argument("--fps", type=int, default=20, help="frames per second of the animation (default 20)")
    p.set_defaults(handler=_run)


def _add_validate(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    p = sub.add_parser(
        "validate",
        help="check a scenario file",
        description="Check a scenario file; prints 'ok: N followers, M obstacles' or the error.",
    )
    p.add_argument("file", help="scenario file (.json or .toml)")
    p.set_defaults(handler=_validate)


def _add_fit(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    p = sub.add_parser(
        "fit",
        help="fit the minimum-area ellipse enclosing the points of a CSV file",
        description=(
            "Fit the minimum-area ellipse enclosing the points of a CSV file of x,y rows (a header "
            "line is optional) and print its center, semi-axes a and b, orientation phi and area, "
            "or with --json an obstacle entry for a scenario file."
        ),
    )
    p.add_argument("file", help="CSV file of x,y rows")
    p.add_argument(
        "--margin",
        type=float,
        default=0.0,
        help="grow the obstacle by this margin first (vehicle radius plus tracking margin; default 0)",
    )
    p.add_argument(
        "--min-half-width",
        type=float,
        metavar="W",
        help="for points all on one line (a wall seen edge-on) or fewer than 3: fit the thin ellipse "
        "along them of half-width W instead of failing (default: fail)",
    )
    p.add_argument("--json", action="store_true", help="print a JSON obstacle entry instead")
    p.add_argument(
        "--omega",
        type=float,
        default=-0.5,
        help="the rotation rate written into the --json entry (rad/s, non-zero; default -0.5)",
    )
    p.set_defaults(handler=_fit)


# The subcommands, in the order `--help` lists them.
_COMMANDS = [_add_run, _add_validate, _add_fit]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (one subparser per command)."""
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="tvset",
        description="Multi-vehicle formation control with obstacle avoidance (time-varying sets).",
    )
    parser.add_argument("--version", action="version", version=f"tvset {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in _COMMANDS:
        add(sub)
    return parser


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split())
    return text or type(err).__name__


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Runs the command line; returns the exit status.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 1 on bad input or a failed run (with a one-line message on stderr),
        2 for usage errors, 141 when the reader of standard output went away (``tvset run
        ... | head -1``: the rest of the output is dropped, silently, and the files asked for
        are still written).
    """
    from ._errors import TvsetError

    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler = args.handler
    global _stdout_closed
    _stdout_closed = False
    try:
        status = handler(args)
        return 141 if _stdout_closed else status
    except (TvsetError, OSError, ValueError, TypeError, ImportError, MemoryError) as err:
        print(f"tvset {args.command}: error: {_one_line(err)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"tvset {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
