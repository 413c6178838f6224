"""One seed, one result on every x86 machine: numpy's AVX-512 math kernels are kept out.

numpy picks its ufunc kernels by the CPU at import. On a CPU with AVX-512 it runs its own (SVML
derived) exp, log, expm1, power, arctan2, cbrt, ... whose last bit differs from the C library's
in a few percent of the inputs (measured with numpy 2.4.6 on an AMD EPYC with AVX-512: exp 5 %,
expm1 6 %, power 5 %, arctan2 3 % of 200 000 random inputs); without AVX-512 numpy calls the C
library. A closed loop amplifies such a bit (a particle's gust, a planner's tie), so the same seed
flew 0.05 m apart on two machines and the golden file (tests/test_golden.py) could not hold.

`testbed/__init__.py` calls `pin_numpy_dispatch()` before anything imports numpy: it sets
NPY_DISABLE_CPU_FEATURES to numpy's AVX-512 feature names unless the variable is already set (an
empty value, `NPY_DISABLE_CPU_FEATURES=`, keeps numpy's own choice: faster on such a CPU, not
reproducible elsewhere). Child processes (batch workers) inherit the variable. When numpy was
imported first with AVX-512 kernels active, a warning says so; the results are then those of
this CPU. AVX2 and older kernels stay: numpy's AVX2 float64 math calls the C library too.
"""

from __future__ import annotations

import os
import sys
import warnings
from importlib import metadata

ENV = "NPY_DISABLE_CPU_FEATURES"
"""numpy's variable naming the dispatched CPU features it must not use (read at its import)."""
AVX512_FEATURES_NEW = "X86_V4 AVX512_ICL AVX512_SPR"
"""numpy >= 2.4's names of its AVX-512 dispatch targets."""
AVX512_FEATURES_OLD = "AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR"
"""numpy < 2.4's names of the same."""


def avx512_names(numpy_version: str) -> str:
    """The value of NPY_DISABLE_CPU_FEATURES that keeps numpy `numpy_version` off AVX-512."""
    major, minor = (int(p) for p in numpy_version.split(".")[:2])
    return AVX512_FEATURES_NEW if (major, minor) >= (2, 4) else AVX512_FEATURES_OLD


def active_avx512_kernels() -> list[str]:
    """The AVX-512 dispatch targets the imported numpy is using (imports numpy; [] when none)."""
    import numpy as np

    umath = getattr(np, "_core", None) or np.core
    features = umath._multiarray_umath.__cpu_features__
    dispatch = umath._multiarray_umath.__cpu_dispatch__
    return [f for f in dispatch if features.get(f) and ("AVX512" in f or f == "X86_V4")]


def pin_numpy_dispatch() -> None:
    """Set NPY_DISABLE_CPU_FEATURES before numpy's import (module docstring); warn when too late."""
    if ENV in os.environ:
        return
    if "numpy" not in sys.modules:
        os.environ[ENV] = avx512_names(metadata.version("numpy"))
        return
    active = active_avx512_kernels()
    if active:
        warnings.warn(f"numpy was imported before testbed and runs its AVX-512 kernels ({', '.join(active)}): "
                      f"results can differ in the last bits from other machines; import testbed first, or set "
                      f"{ENV}=\"{avx512_names(metadata.version('numpy'))}\" before starting Python",
                      RuntimeWarning, stacklevel=3)
