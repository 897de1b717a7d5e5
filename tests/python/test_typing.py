"""The package's types as a type checker sees them (``mypy --strict`` on the installed package):
the overloads give the narrow type of each call form, and a wrong use is an error."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

pytest.importorskip("mypy")

# Each line uses a result as the narrow type its call form has (a float, an array, a list of
# results, a BatchResult); with the broad Union types these were errors.
GOOD = """
import numpy as np
import numpy.typing as npt
import tvset

e = tvset.Ellipse([0.0, 0.0], 2.0, 1.0)
one: float = e.level((1.0, 1.0))
rows: npt.NDArray[np.float64] = e.level([[1.0, 1.0], [0.0, 0.0]])
lowest = e.level(np.zeros((5, 2))).min()
inside: bool = e.contains([1.0, 1.0])
hits: npt.NDArray[np.bool_] = e.segment_hits_interior([[0.0, 0.0]], [[1.0, 1.0]])
s = tvset.Scenario.paper()
runs = tvset.simulate_many([s], t_end=1.0)
error: float = runs[0].final_formation_error
batch = tvset.simulate_many([s], t_end=1.0, stack=True)
shape = batch.states.shape
mixed = tvset.simulate_many([s], t_end=1.0, return_errors=True)
failed = [r for r in mixed if isinstance(r, Exception)]
"""

# Uses the checker must refuse: a list of results is not a BatchResult, an array is not a float.
BAD = {
    "runs_are_a_list": "import tvset\nb: tvset.BatchResult = tvset.simulate_many([tvset.Scenario.paper()])\n",
    "rows_give_an_array": (
        "import tvset\nx: float = tvset.Ellipse([0.0, 0.0], 2.0, 1.0).level([[1.0, 1.0], [0.0, 0.0]])\n"
    ),
    "errors_are_in_the_list": (
        "import tvset\nfrom typing import List\n"
        "r: List[tvset.SimResult] = tvset.simulate_many([tvset.Scenario.paper()], return_errors=True)\n"
    ),
}


def mypy(tmp_path, name: str, code: str) -> subprocess.CompletedProcess[str]:
    path = tmp_path / f"{name}.py"
    path.write_text(textwrap.dedent(code))
    return subprocess.run(
        [sys.executable, "-m", "mypy", "--strict", "--no-incremental", "--follow-imports=silent", str(path)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=600,
    )


def test_the_pure_python_modules_type_check_against_their_overloads(tmp_path):
    # (stubtest checks the compiled module's stubs; this, the overloads of simulate_many against
    # its body, and the rest of the pure-Python part as installed.)
    out = subprocess.run(
        [sys.executable, "-m", "mypy", "--strict", "--no-incremental", "-m", "tvset._result", "-m", "tvset.__main__"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=600,
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_each_call_form_has_its_narrow_type(tmp_path):
    out = mypy(tmp_path, "good", GOOD)
    assert out.returncode == 0, out.stdout + out.stderr


@pytest.mark.parametrize("name", sorted(BAD))
def test_a_wrong_use_is_a_type_error(tmp_path, name):
    out = mypy(tmp_path, name, BAD[name])
    assert out.returncode == 1 and "Incompatible types in assignment" in out.stdout, out.stdout + out.stderr
