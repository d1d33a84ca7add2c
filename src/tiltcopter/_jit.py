"""Numba set-up made once, before anything compiles.

The one-vehicle kernels loop across 4 rotors; LLVM does not vectorise loops of fewer than 16
known iterations when they need run-time alias checks (every kernel array may alias every
other as far as it knows), so the threshold is lowered to 2 (a process-wide LLVM option: it
changes which loops are vectorised, never a result).

On AVX-512 CPUs LLVM's tuning prefers 256-bit vectors; the kernels' loops across vehicles
run about 30 % faster with the full 512-bit width, so the host features are handed to Numba
with that preference removed.  A user's own ``NUMBA_CPU_NAME`` / ``NUMBA_CPU_FEATURES``
(e.g. for a cache shared by different machines) is left alone.
"""

from __future__ import annotations

import os
import sys


def configure() -> None:
    import llvmlite.binding as ll

    ll.set_option("", "-vectorizer-min-trip-count=2")
    if "NUMBA_CPU_FEATURES" in os.environ or "NUMBA_CPU_NAME" in os.environ:
        return
    features = ll.get_host_cpu_features().flatten()
    if "+avx512f" not in features.split(","):
        return
    os.environ["NUMBA_CPU_FEATURES"] = features + ",-prefer-256-bit"
    if "numba" in sys.modules:      # read already: takes effect if nothing has compiled yet
        from numba.core import config
        config.CPU_FEATURES = os.environ["NUMBA_CPU_FEATURES"]
