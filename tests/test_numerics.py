"""numpy's math is the C library's wherever testbed runs (testbed/numerics.py): on a CPU with
AVX-512 numpy would otherwise pick kernels whose last bits differ, and one seed would fly
differently from one machine to the next."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

CHECK = """
import math, random
import testbed
import numpy as np
rng = random.Random(0)
x = [rng.uniform(-20.0, 20.0) for _ in range(20000)]
y = [rng.uniform(0.01, 30.0) for _ in range(20000)]
a, b = np.array(x), np.array(y)
pairs = {
    "exp": (np.exp(a), [math.exp(v) for v in x]),
    "expm1": (np.expm1(a), [math.expm1(v) for v in x]),
    "log": (np.log(b), [math.log(v) for v in y]),
    "power": (b ** 2.5, [v ** 2.5 for v in y]),
    "arctan2": (np.arctan2(a, b), [math.atan2(u, v) for u, v in zip(x, y)]),
}
print(" ".join(k for k, (arr, ref) in pairs.items() if arr.tolist() != ref))
"""


def _python(code: str, **env: str) -> subprocess.CompletedProcess:
    base = {k: v for k, v in os.environ.items() if k != "NPY_DISABLE_CPU_FEATURES"}
    return subprocess.run([sys.executable, "-W", "always", "-c", code], env={**base, **env},
                          capture_output=True, text=True, timeout=120, check=True)


def test_numpy_math_is_the_c_librarys_bit_for_bit_after_import_testbed():
    """A fresh interpreter that imports testbed first: exp, expm1, log, power and arctan2 of
    numpy arrays equal Python's math module (the C library) on 20 000 inputs each."""
    out = _python(CHECK)
    assert out.stdout.strip() == "", f"numpy differs from the C library in: {out.stdout.strip()}"


def test_the_setting_reaches_child_processes_and_a_users_own_value_is_kept():
    code = "import os, testbed; print(os.environ['NPY_DISABLE_CPU_FEATURES'])"
    assert "AVX512" in _python(code).stdout
    assert _python(code, NPY_DISABLE_CPU_FEATURES="").stdout == "\n"


def test_numpy_imported_first_with_avx512_kernels_is_warned_about():
    from testbed.numerics import active_avx512_kernels

    code = "import numpy; import testbed; from testbed.numerics import active_avx512_kernels as a; print(a())"
    out = _python(code)
    if out.stdout.strip() == "[]":
        pytest.skip("this CPU has no AVX-512: numpy's kernels are the C library's whatever the order")
    assert "numpy was imported before testbed" in out.stderr
    assert active_avx512_kernels() == []  # this test process imported testbed first (conftest.py)


NUMERIC_LIBRARIES = {"numpy", "scipy", "matplotlib", "numba", "pandas"}
"""Libraries that import numpy: a script must import testbed before any of them."""


def _first_imports(path):
    """The top-level packages a script imports at module level, in order."""
    import ast

    names = []
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.Import):
            names += [a.name.split(".")[0] for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module.split(".")[0])
    return names


def test_every_script_imports_testbed_before_numpy():
    """The benchmarks and docs scripts run their own interpreters: one that imported numpy first
    would fly with this CPU's kernels (and warn), so its figures would depend on the machine."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    scripts = sorted((root / "benchmarks").glob("*.py")) + sorted((root / "docs").glob("*.py"))
    assert len(scripts) >= 5
    late = []
    for path in scripts:
        names = _first_imports(path)
        numeric = [i for i, n in enumerate(names) if n in NUMERIC_LIBRARIES]
        if numeric and ("testbed" not in names or names.index("testbed") > numeric[0]):
            late.append(path.name)
    assert not late, f"import testbed before numpy (testbed/numerics.py) in: {late}"
