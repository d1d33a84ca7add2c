"""Where the engine's compiled kernels are kept, the notice while they compile, and warming them.

The kernels compile once per machine (per CPU kind and source version) and are cached on disk:

* ``$TILTCOPTER_CACHE_DIR`` if set (a folder shared by the nodes of a cluster, say);
* else, if ``$NUMBA_CACHE_DIR`` is set, Numba's own place under it;
* else ``$XDG_CACHE_HOME/tiltcopter`` (``~/.cache/tiltcopter``), for an editable install and an
  install into a read-only ``site-packages`` alike.

Only the engine's own source files are located there (a cache locator that claims nothing else).
``tiltcopter warm`` (or :func:`warm`) compiles every kernel set ahead of use;
``tiltcopter.distributed.WarmKernels`` does it on each dask worker, one worker per machine at a
time (a file lock in the cache folder), so that a fresh cluster compiles once per node kind.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time

from numba.core import event
from numba.core.caching import CacheImpl, UserProvidedCacheLocator

__all__ = ["cache_dir", "compile_notice", "warm"]

PACKAGE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def cache_dir() -> str | None:
    """The folder of the engine's cache, or None where Numba's own ``NUMBA_CACHE_DIR`` decides."""
    d = os.environ.get("TILTCOPTER_CACHE_DIR")
    if d:
        return os.path.abspath(d)
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "tiltcopter")


class EngineCacheLocator(UserProvidedCacheLocator):
    """Numba cache locator for the files of the tiltcopter package alone (others fall through)."""

    def __init__(self, py_func, py_file):
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        rel = os.path.relpath(os.path.dirname(os.path.abspath(py_file)), PACKAGE)
        self._cache_path = os.path.join(cache_dir(), rel)

    @classmethod
    def from_function(cls, py_func, py_file):
        if cache_dir() is None or not os.path.abspath(py_file).startswith(PACKAGE + os.sep):
            return None
        return super(UserProvidedCacheLocator, cls).from_function(py_func, py_file)


if EngineCacheLocator not in CacheImpl._locator_classes:
    CacheImpl._locator_classes.insert(0, EngineCacheLocator)


class _Notice(event.Listener):
    """Counts the engine's compilations; after a second, one line on stderr, rewritten in place."""

    def __init__(self, what: str):
        self.what = what
        self.done = 0
        self.current = ""
        self.depth = 0
        self.t0 = time.perf_counter()
        self.shown = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._tick, daemon=True)

    def on_start(self, ev):
        name = getattr(ev.data.get("dispatcher"), "py_func", None)
        if name is not None and name.__module__.startswith("tiltcopter"):
            self.depth += 1
            self.current = name.__name__

    def on_end(self, ev):
        name = getattr(ev.data.get("dispatcher"), "py_func", None)
        if name is not None and name.__module__.startswith("tiltcopter"):
            self.depth -= 1
            self.done += 1

    def _line(self) -> str:
        where = cache_dir() or os.environ.get("NUMBA_CACHE_DIR", "")
        return (f"\rtiltcopter: compiling {self.what} for this machine, once (cached in {where}): "
                f"{self.done} functions, {time.perf_counter() - self.t0:4.0f} s  [{self.current}]\033[K")

    def _tick(self):
        while not self._stop.wait(0.5):
            if self.done or self.depth:
                if time.perf_counter() - self.t0 >= 1.0:
                    sys.stderr.write(self._line())
                    sys.stderr.flush()
                    self.shown = True

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        if self.shown:
            sys.stderr.write(self._line().replace("compiling", "compiled") + "\n")
            sys.stderr.flush()


@contextlib.contextmanager
def compile_notice(what: str = "the engine's kernels"):
    """While the block runs, a line on stderr whenever the engine compiles for more than a second."""
    notice = _Notice(what)
    with notice, event.install_listener("numba:compile", notice):
        yield notice


def warm(chunks=(1, 8)) -> float:
    """Compile (or load from the cache) every kernel the public API uses, for each chunk width in
    ``chunks``: the built-in controller with both allocators, sensors on and off, wind, an
    aerodynamic table, a Python controller.  Returns the seconds it took.  Concurrent calls on
    one machine (workers of a cluster) take turns, so that one compiles and the others load."""
    import numpy as np

    from ..control.config import AllocationConfig, ControllerConfig
    from ..plant.wind import Wind
    from ..vehicle import Vehicle
    from .simulate import simulate

    t0 = time.perf_counter()
    folder = cache_dir() or os.environ.get("NUMBA_CACHE_DIR") or PACKAGE
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, ".warm.lock"), "a") as lock:
        try:
            import fcntl
            fcntl.flock(lock, fcntl.LOCK_EX)
        except ImportError:      # not POSIX: no turns, each compiles or loads
            pass
        v = Vehicle.from_preset("double-tilt")
        table = v.replace(aero__model="table", aero__table="rotor-hull-drag.csv")
        paper = ControllerConfig.for_vehicle(v, allocation=AllocationConfig(method="paper"))
        ref = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
        N = v.n_arms
        hover = np.r_[np.full(2 * N, np.pi / 2), np.full(N, 500.0)]
        with compile_notice():
            for C in chunks:
                vs = [v] * C
                simulate(vs, 0.01, reference=ref)
                simulate(vs, 0.01, reference=ref, sensors=False,
                         wind=Wind(mean_W=(1.0, 0.0, 0.0), turbulence="dryden", w20=5.0))
                simulate(vs, 0.01, reference=ref, gains=paper)
                simulate([table] * C, 0.01, reference=ref)
                simulate(vs, 0.01, controller=lambda t, y: hover, control_rate=250)
                # on threads, a Python controller's commands are held by py_command (two chunks at least)
                simulate([v] * (2 * C), 0.01, controller=lambda t, y: hover, control_rate=250, parallel=True)
    return time.perf_counter() - t0
