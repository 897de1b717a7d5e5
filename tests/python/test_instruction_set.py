"""The installed extension picks its vector loop's instruction set at run time (a wheel built
for any x86-64 runs AVX2 or AVX-512 where the processor has it), and every instruction set
gives the same results bit for bit: runs in fresh interpreters under each ``TVSET_SIMD``."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys

import tvset

ORDER = ["baseline", "avx2", "avx512"]

CHILD = r"""
import hashlib, numpy as np, tvset
h = hashlib.sha256()
for s, kw in [
    (tvset.Scenario.paper(), dict(t_end=30.0)),
    (tvset.Scenario.grid(300, 20), dict(t_end=2.0, record_every=3)),
    (tvset.Scenario.grid(37), dict(t_end=5.0)),
]:
    r = tvset.simulate(s, **kw)
    for a in (r.states, r.controls, r.leader, r.min_level, r.formation_error):
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(repr(r.events).encode())
print(tvset.instruction_set(), h.hexdigest())
"""


def run_child(simd: str | None) -> tuple[str, str]:
    env = dict(os.environ)
    env.pop("TVSET_SIMD", None)
    if simd is not None:
        env["TVSET_SIMD"] = simd
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True)
    isa, digest = out.stdout.split()
    return isa, digest


def test_every_instruction_set_gives_the_same_bits():
    best, reference = run_child(None)
    assert best in ORDER
    available = ORDER[: ORDER.index(best) + 1]
    for simd in available:
        isa, digest = run_child(simd)
        # The child ran what it was asked for, and got the same bits.
        assert isa == simd
        assert digest == reference, f"{simd} differs from {best}"
    # Asking for more than the processor has, or for nonsense, gives the widest it has.
    assert run_child("avx512")[0] == best
    assert run_child("no-such-isa")[0] == best


def test_this_process_reports_a_known_instruction_set():
    assert tvset.instruction_set() in ORDER
    assert tvset.instruction_set() == tvset.instruction_set()
