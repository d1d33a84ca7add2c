"""Where the engine's compiled kernels are kept, the notice while they compile, and warming them.

The kernels compile once per machine (per CPU kind and source version) and are cached on disk.
The first flight of a kind (one vehicle or a chunked batch) starts a helper process, and the
two compile the loop's leaf kernels between them, each kernel once (``compile_leaves``: a lock
per kernel in the cache folder; the helper starts with the controller, the longest), before the
main process compiles the loop itself; the helper then compiles the other chunk width's whole
set, so that a later batch finds its kernels cached.  Where they are cached:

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

__all__ = ["cache_dir", "compile_notice", "warm", "leaf_kernels", "compile_leaves", "leaf_addresses", "start_helper",
           "mark_ready"]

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


_SOURCES: list = []


def compiled_sources() -> list[str]:
    """The package's files whose code is compiled: those that define kernels (``njit``,
    ``cfunc``, intrinsics) and the package modules they import (a kernel compiles functions of
    other files: the random draws, the allocators' limits, the plug-ins' kernels), so that each
    cached kernel is as fresh as all of them, not its own file alone."""
    import re

    if not _SOURCES:
        texts = {}
        for root, _, names in os.walk(PACKAGE):
            for name in names:
                if name.endswith(".py"):
                    path = os.path.join(root, name)
                    with open(path, encoding="utf-8", errors="replace") as f:
                        texts[path] = f.read()
        found = {p for p, t in texts.items() if re.search(r"njit|cfunc|@intrinsic", t)}
        for path in list(found):
            here = os.path.dirname(path)
            # module-level imports (those inside functions serve the Python side)
            # (one line, or names in parentheses over several)
            pattern = r"^from (\.+)([\w.]*) import (?:\(([\w,\s]+)\)|([\w, ]+))"
            for dots, mod, listed, names in re.findall(pattern, texts[path], re.M):
                base = here
                for _ in range(len(dots) - 1):
                    base = os.path.dirname(base)
                target = os.path.join(base, *mod.split(".")) if mod else base
                # a module (``from .a import x``), or modules of a package (``from .. import a``)
                cands = [target + ".py"] + [os.path.join(target, n.split()[0] + ".py")
                                            for n in (listed or names).split(",") if n.strip()]
                found.update(c for c in cands if c in texts)
        _SOURCES.extend(sorted(found))
    return _SOURCES


def source_stamp() -> str:
    """A digest of the compiled sources' names, sizes and modification times (and Numba's version,
    and the test setting ``kernels.compiler.LEAN_POISON``)."""
    import hashlib

    import numba

    h = hashlib.sha1(numba.__version__.encode() + os.environ.get("TILTCOPTER_LEAN_POISON", "").encode())
    for path in compiled_sources():
        st = os.stat(path)
        h.update(f"{os.path.relpath(path, PACKAGE)}:{st.st_mtime_ns}:{st.st_size};".encode())
    return h.hexdigest()


class EngineCacheLocator(UserProvidedCacheLocator):
    """Numba cache locator for the files of the tiltcopter package alone (others fall through):
    in ``cache_dir()`` (or Numba's ``NUMBA_CACHE_DIR``), fresh while every compiled source is."""

    def __init__(self, py_func, py_file):
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        base = cache_dir()
        if base is None:
            from numba.core import config
            self._cache_path = os.path.join(config.CACHE_DIR, self.get_suitable_cache_subpath(py_file))
        else:
            rel = os.path.relpath(os.path.dirname(os.path.abspath(py_file)), PACKAGE)
            self._cache_path = os.path.join(base, rel)

    def get_source_stamp(self):
        return source_stamp()

    @classmethod
    def from_function(cls, py_func, py_file):
        if not os.path.abspath(py_file).startswith(PACKAGE + os.sep):
            return None
        if cache_dir() is None:
            from numba.core import config
            if not config.CACHE_DIR:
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
        tty = sys.stderr.isatty()
        while not self._stop.wait(0.5):
            if (self.done or self.depth) and time.perf_counter() - self.t0 >= 1.0 and (tty or not self.shown):
                # on a terminal the line is rewritten in place; in a log, written once (and once done)
                sys.stderr.write(self._line() if tty else self._line().lstrip("\r").replace("\033[K", "") + "\n")
                sys.stderr.flush()
                self.shown = True

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        if self.shown:
            line = self._line().replace("compiling", "compiled")
            sys.stderr.write((line if sys.stderr.isatty() else line.lstrip("\r").replace("\033[K", "")) + "\n")
            sys.stderr.flush()


_ACTIVE: list = []


@contextlib.contextmanager
def compile_notice(what: str = "the engine's kernels"):
    """While the block runs, a line on stderr whenever the engine compiles for more than a second
    (within an outer block, the outer one's line counts for both)."""
    if _ACTIVE:
        yield _ACTIVE[-1]
        return
    notice = _Notice(what)
    with notice, event.install_listener("numba:compile", notice):
        _ACTIVE.append(notice)
        try:
            yield notice
        finally:
            _ACTIVE.pop()


_WARMING: list = []      # non-empty while warm() runs: it compiles everything itself, no helper


def warm(chunks=(1, 8)) -> float:
    """Compile (or load from the cache) every kernel the public API uses, for each chunk width in
    ``chunks``: the built-in controller with both allocators, sensors on and off, wind, an
    aerodynamic table, the aerodynamic moments, the moving mass distribution, the wind set-up (its torque estimate), a Python controller on one thread and on several.  Returns the seconds it
    took.  The widths after the first compile in parallel processes (one each).  Concurrent calls
    on one machine (workers of a cluster) take turns on a file lock in the cache folder, so that
    one compiles and the others load."""
    import subprocess

    t0 = time.perf_counter()
    os.makedirs(_folder(), exist_ok=True)
    with open(os.path.join(_folder(), ".warm.lock"), "a") as lock:
        with contextlib.suppress(ImportError):      # not POSIX: no turns, each compiles or loads
            import fcntl
            fcntl.flock(lock, fcntl.LOCK_EX)
        others = [subprocess.Popen([sys.executable, "-m", "tiltcopter.engine.compiling", "warm", str(C)],
                                   stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                   env=dict(os.environ, TILTCOPTER_HELPER="1")) for C in chunks[1:]]
        _WARMING.append(True)
        try:
            with compile_notice():
                for C in chunks[:1]:
                    _warm_width(C)
                for p in others:
                    p.wait()
        finally:
            _WARMING.pop()
    return time.perf_counter() - t0


def _warm_width(C: int) -> None:
    """``warm``'s flights for chunk width ``C``."""
    import numpy as np

    from ..control.config import AllocationConfig, ControllerConfig
    from ..plant.faults import Fault
    from ..plant.wind import Wind
    from ..vehicle import Vehicle
    from .simulate import simulate

    v = Vehicle.from_preset("double-tilt")
    table = v.replace(aero__model="table", aero__table="rotor-hull-drag.csv")
    paper = ControllerConfig.for_vehicle(v, allocation=AllocationConfig(method="paper"))
    hover = np.r_[np.full(2 * v.n_arms, np.pi / 2), np.full(v.n_arms, 500.0)]
    ref = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    vs = [v] * C
    simulate(vs, 0.01, reference=ref)
    simulate(vs, 0.01, reference=ref, sensors=False, wind=Wind(mean_W=(1.0, 0.0, 0.0), turbulence="dryden", w20=5.0))
    simulate(vs, 0.01, reference=ref, gains=paper)
    simulate([table] * C, 0.01, reference=ref)
    simulate(vs, 0.01, reference=ref, moving_mass=True)
    simulate([Vehicle.from_preset("double-tilt-aero")] * C, 0.01, reference=ref)
    simulate(vs, 0.01, reference=ref, gains=ControllerConfig.for_wind(v, allocation=AllocationConfig(method="exact")))
    simulate(vs, 0.01, reference=ref, faults=[Fault(0, 0.0, "coast", told_after=0.0)])     # the present-state plug-in
    simulate(vs, 0.01, controller=lambda t, y: hover, control_rate=250)
    # on threads, a Python controller's commands are held by py_command (two chunks at least)
    simulate([v] * (2 * C), 0.01, controller=lambda t, y: hover, control_rate=250, parallel=True)


def _folder() -> str:
    return cache_dir() or os.environ.get("NUMBA_CACHE_DIR") or os.path.join(PACKAGE, "__pycache__")


def _stamp() -> str:
    return source_stamp()[:16]


def _marker(C: int, slots: int) -> str:
    return os.path.join(_folder(), f".ready-{C}-{slots}-{_stamp()}")


def mark_ready(C: int, slots: int) -> None:
    """Note in the cache folder that the kernels of chunk width ``C`` have flown (compiled)."""
    with contextlib.suppress(OSError):
        os.makedirs(_folder(), exist_ok=True)
        open(_marker(C, slots), "a").close()


def start_helper(C: int, N: int) -> bool:
    """Start the helper process (see the module's docstring) unless the kernels of chunk width
    ``C`` are known cached, or this process is a helper; True if started."""
    import subprocess

    from .batch import rotor_slots

    if _WARMING or os.environ.get("TILTCOPTER_HELPER") or os.path.exists(_marker(C, rotor_slots(N))):
        return False
    try:
        subprocess.Popen([sys.executable, "-m", "tiltcopter.engine.compiling", str(C), str(N)],
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         env=dict(os.environ, TILTCOPTER_HELPER="1"), start_new_session=True)
    except OSError:
        return False
    return True


def leaf_kernels(C: int, N: int) -> list:
    """``(dispatcher, signature)`` of every kernel the loop calls by address (``kernels.LEAVES``,
    in that order), with the argument types it passes (1-D C-contiguous arrays, int64, float64,
    booleans)."""
    import numba
    import numpy as np

    from . import kernels as k
    from .batch import rotor_slots, tag_of

    tag, NM = tag_of(C, N), rotor_slots(N)
    n = (13 + 6 * NM) * C
    z = np.zeros
    Z, P, U, TAB = z(n), z((k.NV + k.NR * NM) * C), z((4 * NM + 3) * C), z(1)
    S, Y, BIAS, XW, RING = z(k.NPID * C), z(k.y_fields(0) * C), z(k.bias_fields(C) * C), z(5 * C), z(7 * C)
    KEY, status, REFT = np.zeros(3 * C, np.uint64), np.zeros(C, np.int64), z((2, k.NREF * C))
    WR, FR, FW, CW, lim = z(6 * C), z(k.fr_fields(NM, C)), z(k.fw_fields(NM, C)), z(k.cw_fields(NM, C)), z(4)
    i, x, b = 1, 1.0, True
    calls = {"chunk_mode": (tag, P, b, b, x), "apply_faults": (tag, i, Z, P, z((0, 3 * C))),
             "wind_set": (tag, P, U, XW, x), "sense": (tag, i, Z, P, Y, BIAS, RING, KEY, i, i, i, x),
             "estimate": (tag, i, P, Y, i, i, x, BIAS), "detect_faults": (tag, Z, P, U, status),
             "allocate_chunk": (tag, Z, P, U, status, CW, WR, WR, WR),
             "control_update": (tag, i, Z, P, REFT, i, S, Y, U, x, b, i, status, CW, WR, WR, WR, WR, WR, i, i),
             "derivative": (tag, Z, P, U, Z, WR, FR, FW, i, TAB), "sense_after": (tag, i, Z, P, Z, Y, BIAS, KEY, i),
             "true_measurement": (tag, Z, Z, P, Y), "rk4_step": (tag, Z, P, U, x, Z, Z, Z, Z, Z, Z, WR, FR, FW, i, TAB),
             "wind_advance": (tag, i, P, XW, KEY, z(10)), "_check_exit": (tag, Z, Z, status, z(C), x, lim)}
    calls = [(getattr(k, name), calls[name]) for name in k.LEAVES]
    return [(d, tuple(numba.typeof(a) for a in args)) for d, args in calls]


def _lock(name: str):
    """An open file in the cache folder whose exclusive ``flock`` says "being compiled" (None
    where the folder cannot be written: each process then compiles what it needs).  One file
    per kernel and chunk width, whatever the source version, so that they do not pile up."""
    try:
        os.makedirs(_folder(), exist_ok=True)
        return open(os.path.join(_folder(), f".compiling-{name}"), "a")
    except OSError:
        return None


def compile_leaves(C: int, N: int, helper: bool = False) -> None:
    """Compile (or load) the loop's leaf kernels for chunk width ``C`` beside the other process
    of a first flight, each once: a process takes a kernel's lock before compiling it, and one
    the other holds waits until the end, when it loads from the cache what the other has compiled.
    The helper starts with the controller, the longest compile (``allocate_chunk``, then
    ``control_update``, which types it), then takes the others from the last; the main process
    takes them from the first, the controller last."""
    from .batch import rotor_slots

    try:
        import fcntl
    except ImportError:         # not POSIX: no locks, each process compiles what it needs
        fcntl = None
    leaves = leaf_kernels(C, N)
    ctl = [x for x in leaves if x[0].py_func.__name__ in ("allocate_chunk", "control_update")]
    rest = [x for x in leaves if x not in ctl]
    leaves = ctl + rest[::-1] if helper else rest + ctl
    later = []
    for disp, sig in leaves:
        if sig in disp.overloads:
            continue
        f = _lock(f"{C}-{rotor_slots(N)}-{disp.py_func.__name__}") if fcntl else None
        if f is not None:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                f.close()
                later.append((disp, sig))
                continue
        try:
            disp.compile(sig)
        finally:
            if f is not None:
                f.close()
    for disp, sig in later:
        if _ACTIVE:     # the notice's line names what it waits for
            _ACTIVE[-1].current = f"{disp.py_func.__name__}, in the other process"
        f = _lock(f"{C}-{rotor_slots(N)}-{disp.py_func.__name__}")
        try:
            if f is not None:
                fcntl.flock(f, fcntl.LOCK_EX)       # the other process's compile done: load it
            disp.compile(sig)
        finally:
            if f is not None:
                f.close()


_ADDRESSES: dict = {}


def leaf_addresses(C: int, N: int):
    """The addresses of the loop's leaf kernels (``kernels.LEAVES``' order; ``opt``'s entries from
    ``kernels.OPT_LEAF``) for chunk width ``C`` and ``N`` arms, compiled or loaded first
    (``compile_leaves``)."""
    import numpy as np

    from .batch import rotor_slots

    key = (C, rotor_slots(N))
    if key not in _ADDRESSES:
        compile_leaves(C, N)
        out = []
        for disp, sig in leaf_kernels(C, N):
            cres = disp.overloads[sig]
            out.append(cres.library.get_pointer_to_function(cres.fndesc.llvm_func_name))
        _ADDRESSES[key] = np.array(out, dtype=np.int64)
    return _ADDRESSES[key]


def _helper(C: int, N: int, wait_s: float = 120.0) -> None:
    """The helper process: chunk width ``C``'s leaf kernels (``compile_leaves``), then, once the
    flight that started it has flown (its ready marker; the loop's own compile is the main
    process's alone, and two cores are not shared with a third job), the other width's set."""
    from .batch import rotor_slots

    compile_leaves(C, N, helper=True)
    t0 = time.perf_counter()
    while not os.path.exists(_marker(C, rotor_slots(N))) and time.perf_counter() - t0 < wait_s:
        time.sleep(0.2)
    _WARMING.append(True)
    _warm_width(8 if C == 1 else 1)


if __name__ == "__main__":
    if sys.argv[1] == "warm":       # one chunk width of warm(), in its own process (no lock: the caller holds it)
        _WARMING.append(True)
        _warm_width(int(sys.argv[2]))
    else:
        _helper(int(sys.argv[1]), int(sys.argv[2]))
