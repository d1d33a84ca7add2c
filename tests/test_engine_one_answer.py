"""The engine's compile model: one set of kernels per chunk width for every arm count, and one
answer per vehicle whatever the batch around it (its size, the vehicle's place, the chunking,
threads, the other vehicles' parameters)."""

import numpy as np
import pytest

from tiltcopter import Vehicle, simulate
from tiltcopter.control.config import AllocationConfig, ControllerConfig
from tiltcopter.engine import kernels as k
from tiltcopter.engine import plugins
from tiltcopter.engine import random as engine_random
from tiltcopter.plant import Wind
from tiltcopter.plant.faults import Fault

V = Vehicle.from_preset("double-tilt")
REF = np.r_[0.3, -0.2, 1.0, 0.0, np.sin(0.3), 0.0, np.cos(0.3)]      # rolled 0.6 rad
FIELDS = ("state", "servo", "motor", "commands", "measurement", "reference", "wrench", "status", "exit_time")


def _arms(n: int) -> Vehicle:
    return Vehicle.from_dict({"extends": "double-tilt", "name": f"{n}-arm", "n_arms": n,
                              "spin": [1 if i % 2 == 0 else -1 for i in range(n)]})


def _same(a, b, i: int, j: int) -> None:
    for f in FIELDS:
        x, y = getattr(a, f)[i], getattr(b, f)[j]
        assert np.array_equal(x, y, equal_nan=True), f


def _signatures() -> dict:
    out = {f"{mod.__name__}.{name}": len(obj.signatures) for mod in (k, engine_random)
           for name, obj in vars(mod).items() if hasattr(obj, "signatures") and hasattr(obj, "py_func")}
    out["plug-ins"] = plugins.compiled()
    return out


def test_a_vehicle_alone_equals_itself_anywhere_in_any_batch():
    """The same vehicle, seed and reference: bit for bit alone (scalar kernels, C = 1) and at
    several places in batches of 5 (C = 1), 8 and 21 (C = 8, a padded last chunk), beside
    vehicles that take other code paths: a single-tilt one (allocated vehicle by vehicle, not
    in the loop across the chunk) and one whose fast servos make RK4 stages take their sines
    and cosines in full (a chunk-wide choice before)."""
    heavy = V.replace(body__mass=1.1)
    fast = V.replace(arms__alpha__servo__rate_limit=None, arms__alpha__servo__cutoff_hz=300.0,
                     arms__beta__servo__rate_limit=None, arms__beta__servo__cutoff_hz=300.0)
    others = [Vehicle.from_preset("single-tilt"), fast, V]
    one = simulate(heavy, 0.3, reference=REF, seeds=42)
    for B, place in ((5, 3), (8, 0), (8, 7), (21, 17), (21, 20)):
        batch = [others[j % 3] for j in range(B)]
        batch[place] = heavy
        seeds = np.arange(B) + 100
        seeds[place] = 42
        many = simulate(batch, 0.3, reference=REF, seeds=seeds, parallel=False)
        _same(one, many, 0, place)


def test_threads_and_chunk_ranges_give_the_same_bits():
    """A batch of 150 heterogeneous vehicles (masses, architectures) on all threads equals the
    same batch on one thread, vehicle by vehicle."""
    vs = [V.replace(body__mass=m) if j % 3 else Vehicle.from_preset("single-tilt")
          for j, m in enumerate(np.linspace(0.9, 1.1, 150))]
    a = simulate(vs, 0.2, reference=REF, parallel=False)
    b = simulate(vs, 0.2, reference=REF, parallel=True)
    for j in range(len(vs)):
        _same(a, b, j, j)


@pytest.mark.parametrize("n", [3, 6, 8])
def test_other_arm_counts_alone_equal_themselves_in_a_batch(n):
    """The run-time arm count: a vehicle of ``n`` arms flies (hovers where it was put) and gives
    the same bits alone and in a chunk."""
    v = _arms(n)
    one = simulate(v, 0.3, reference=[0, 0, 0, 0, 0, 0, 1], seeds=5)
    assert one.exit_status(0)[0].name == "FINISHED"
    assert np.max(np.abs(one.state[0][:, :3])) < 0.01
    many = simulate([v if j == 2 else v.replace(body__mass=1.0 + 0.01 * j) for j in range(9)], 0.3,
                    reference=[0, 0, 0, 0, 0, 0, 1], seeds=np.r_[6, 7, 5, 8, 9, 10, 11, 12, 13], parallel=False)
    _same(one, many, 0, 2)


def test_no_compile_after_the_first_calls():
    """Once one vehicle and one batch have flown with each feature (built-in controller with both
    allocators, sensors on and off, wind, an aerodynamic table, a Python controller), other batch
    sizes and arm counts with the same features compile nothing: the dispatchers hold no new
    signature."""
    from tiltcopter.sweep import paper_setup, roll_sweep, tuned_setup

    table = V.replace(aero__model="table", aero__table="rotor-hull-drag.csv")

    def every_feature(vs, ref):
        simulate(vs, 0.02, reference=ref)
        simulate(vs, 0.02, reference=ref, sensors=False, wind=Wind(mean_W=(2.0, 0, 0), turbulence="dryden",
                                                                     w20=5.0))
        simulate(vs, 0.02, reference=ref, gains=ControllerConfig.for_vehicle(vs[0], allocation=AllocationConfig(
            method="paper")))
        N = vs[0].n_arms
        simulate(vs, 0.02, controller=lambda t, y: np.r_[np.full(2 * N, np.pi / 2), np.full(N, 500.0)],
                 control_rate=250)
        simulate(vs, 0.02, controller=lambda t, y: np.r_[np.full(2 * N, np.pi / 2), np.full(N, 500.0)],
                 control_rate=250, parallel=True)

    ref = [0, 0, 0, 0, 0, 0, 1]
    for vs in ([V], [V] * 2, [V] * 16):      # two vehicles: one-vehicle kernels on two threads
        every_feature(vs, ref)
    simulate([table], 0.02, reference=ref)
    simulate([table] * 9, 0.02, reference=ref)
    before = _signatures()
    for vs in ([V] * 3, [V] * 40, [_arms(6)], [_arms(6)] * 11, [_arms(3)] * 2, [_arms(8)] * 8):
        every_feature(vs, ref)
    simulate([table] * 2, 0.02, reference=ref)
    roll_sweep(rolls_deg=[0.0, 30.0], setups=[paper_setup(), tuned_setup("exact")])
    assert _signatures() == before


def test_the_loop_calls_by_address_exactly_the_leaf_signatures_it_is_given():
    """``leaf_kernels`` (what ``leaf_addresses`` compiles and the first flight's helper process
    compiles ahead) names exactly the signatures the loop calls by address: the loop calls the
    code at the address it is given as compiled for the types it passes, so a stale signature
    would call a kernel with arguments it does not read as passed.  The loop and the controller
    are compiled afresh (uncached) on a real flight's arguments, so that they type their calls
    (``TYPED`` keeps every call typed in this process);
    no leaf's code is linked into the loop's (each compiles once, on its own)."""
    import inspect

    import numba as nb

    from tiltcopter.engine.compiling import leaf_kernels

    V = Vehicle.from_preset("double-tilt")
    seen = []
    orig = k.run_serial

    def spy(*a):
        seen.append(a)
        return orig(*a)

    k.run_serial = spy
    try:
        for n in (1, 9):
            simulate([V] * n, 0.01, reference=[0, 0, 0, 0, 0, 0, 1])
    finally:
        k.run_serial = orig
    names = list(inspect.signature(orig.py_func).parameters)
    fresh = nb.njit(**dict(k._OPT, cache=False))(k.run_chunk.py_func)
    fresh_ctl = nb.njit(**dict(k._LEAF, cache=False))(k.control_update.py_func)
    for a in seen:
        args = [x[0] if isinstance(x, np.ndarray) and names[i] not in ("ref_idx", "opt", "limits", "TAB")
                else x for i, x in enumerate(a)]
        sig = tuple(nb.typeof(x) for x in args)
        fresh.compile(sig)
        C = len(a[0][0])
        leaves = leaf_kernels(C, V.n_arms)
        assert [d.py_func.__name__ for d, _ in leaves] == list(k.LEAVES)
        fresh_ctl.compile(dict((d.py_func.__name__, s) for d, s in leaves)["control_update"])
        for disp, leaf_sig in leaves:
            assert leaf_sig in k.TYPED[disp.py_func.__name__], (C, disp.py_func.__name__, k.TYPED)
        # neither the leaves nor the features of plug-ins (engine.plugins) are in the loop's own code
        defined = [line for line in fresh.inspect_llvm(sig).splitlines() if line.startswith("define")]
        for name in k.LEAVES + ("paper_update", "allocate_paper", "tables_add", "table_lookup", "moving_mass",
                                "aero_add", "rotor_torques", "_rotor_torque", "_rotor", "allocate_exact"):
            assert not any(f"{len(name)}{name}" in line for line in defined), name     # mangled: length, name
    # every call typed is one of the signatures given: one per chunk width and rotor slots
    for name, sigs in k.TYPED.items():
        assert sigs <= {s for C in (1, 8) for d, s in leaf_kernels(C, V.n_arms) if d.py_func.__name__ == name}, name


def test_importing_and_flying_leave_numba_and_the_environment_alone():
    """No process-wide side effects: importing tiltcopter and flying leaves ``os.environ``'s
    Numba variables and Numba's vectoriser settings as they were; the engine's chunk kernels
    carry LLVM's 512-bit vector preference on AVX-512 hosts (a function attribute)."""
    import os
    import subprocess
    import sys
    code = ("import os; before = {k: v for k, v in os.environ.items() if k.startswith('NUMBA')}; "
            "from numba.core import config; s = (config.SLP_VECTORIZE, config.LOOP_VECTORIZE, config.CPU_FEATURES); "
            "import tiltcopter as tc; tc.simulate(tc.Vehicle.from_preset('double-tilt'), 0.01); "
            "after = {k: v for k, v in os.environ.items() if k.startswith('NUMBA')}; "
            "print(before == after, s == (config.SLP_VECTORIZE, config.LOOP_VECTORIZE, config.CPU_FEATURES))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=os.environ)
    assert out.stdout.split() == ["True", "True"]

    import llvmlite.binding as ll
    import numba as nb
    wide = "+avx512f" in ll.get_host_cpu_features().flatten().split(",")
    f = nb.njit(error_model="numpy", pipeline_class=k._Compiler)(_sum)     # not cached: its IR is inspectable
    for C in (1, 8):
        assert f(((0,) * C, (0,) * 8, 4), np.arange(4.0)) == 6.0
        # a chunk's kernels prefer 512-bit vectors on AVX-512 hosts, one vehicle's keep LLVM's choice
        assert ('"prefer-vector-width"="512"' in f.inspect_llvm(f.signatures[-1])) == (wide and C > 1)


def _sum(tag, x):
    s = 0.0
    for i in range(x.shape[0]):
        s += x[i]
    return s


def test_default_gains_of_a_batch_are_each_vehicles_own():
    """With ``gains=None`` a batch of vehicles that differ in mass and inertia (made by
    ``Vehicle.replace``, compared rather than shared) flies exactly as with each vehicle's own
    ``ControllerConfig.for_vehicle`` passed in, and its packed gains are those configs', the
    gains once a rotor is out included."""
    vs = [V.replace(body__mass=m, body__inertia=[[0.007 * m, 0, 0], [0, 0.007 * m, 0], [0, 0, 0.012 * m]])
          for m in (0.8, 1.0, 1.3)] + [Vehicle.from_preset("single-tilt").replace(body__mass=1.2)]
    own = [ControllerConfig.for_vehicle(v, allocation=AllocationConfig(method="exact")) for v in vs]
    # a rotor told out at 0.15 s: from then on the slowed attitude gains of each vehicle's own config
    out = [Fault(rotor=1, time=0.1, kind="coast", told_after=0.05)]
    for faults in (None, out):
        a = simulate(vs, 0.3, reference=REF, seeds=[1, 2, 3, 4], faults=faults)
        b = simulate(vs, 0.3, reference=REF, seeds=[1, 2, 3, 4], gains=own, faults=faults)
        for j in range(len(vs)):
            _same(a, b, j, j)
        assert not np.array_equal(a.state[0], a.state[2])      # the gains (and bodies) do differ
        # one vehicle at a time, after another body of the same arms (whose default config is kept)
        for j in (0, 2, 1):
            alone = simulate(vs[j], 0.3, reference=REF, seeds=[j + 1], faults=faults)
            _same(alone, b, 0, j)


def test_a_compile_longer_than_a_second_is_announced_on_one_line(capsys):
    """While the engine compiles for more than a second, stderr carries one line saying what is
    compiled, that it happens once per machine, and how far it is (functions, seconds); nothing
    when nothing compiles."""
    import time

    import numba as nb

    from tiltcopter.engine.compiling import compile_notice

    def twice(x):
        return 2.0 * x
    twice.__module__ = "tiltcopter.engine.test_notice"       # counted as one of the engine's
    with compile_notice():
        assert nb.njit(twice)(1.5) == 3.0
        time.sleep(1.6)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines and all("tiltcopter: compil" in ln for ln in lines)
    assert "once" in lines[-1] and "1 functions" in lines[-1] and lines[-1].startswith("tiltcopter: compiled")
    with compile_notice():
        time.sleep(1.2)
    assert capsys.readouterr().err == ""


def test_a_cached_kernel_is_as_fresh_as_every_file_it_compiles(tmp_path, monkeypatch):
    """The engine's cache entries are keyed on all compiled sources, not on the file that defines
    the entry: a plug-in compiled from plugins.py calls the kernels' functions, and a stale
    plug-in after a change to a kernel's file (a parameter field appended) flew wrong numbers."""
    import os

    from tiltcopter.engine import compiling

    names = {os.path.relpath(p, compiling.PACKAGE) for p in compiling.compiled_sources()}
    parts = {f"engine/kernels/{m}.py" for m in ("compiler", "layout", "mathlib", "plant", "allocation", "estimator",
                                                "controller", "sensors", "wind", "faults", "loop")}
    assert parts | {"engine/random.py", "engine/plugins.py", "control/allocation.py"} <= names
    loc = compiling.EngineCacheLocator.from_function(k.esc.py_func, k.esc.py_func.__code__.co_filename)
    assert loc is not None and loc.get_source_stamp() == compiling.source_stamp()
    f = tmp_path / "kernel_source.py"
    f.write_text("x = 1\n")
    monkeypatch.setattr(compiling, "_SOURCES", [str(f)])
    before = compiling.source_stamp()
    os.utime(f, ns=(f.stat().st_atime_ns, f.stat().st_mtime_ns + 10**9))
    assert compiling.source_stamp() != before


_HOOK = '''
import os
from numba.core import event
from tiltcopter.engine import kernels

out = open(os.path.join(os.environ["LEAF_LOG"], f"{os.getpid()}.txt"), "a", buffering=1)


class Log(event.Listener):
    def on_start(self, ev):
        """Nothing at a compile's start: its end is logged."""

    def on_end(self, ev):
        f = getattr(ev.data.get("dispatcher"), "py_func", None)
        if f is not None and f.__name__ in kernels.LEAVES:
            out.write(f"{f.__name__} {kernels._chunk_width(ev.data['args'])}\\n")


event.register("numba:compile", Log())
'''


def test_a_first_flight_compiles_each_leaf_once_between_its_two_processes(tmp_path):
    """The first flight on a machine (empty caches) compiles every leaf kernel of its chunk
    width exactly once, some in the main process and some in its helper (a lock per kernel keeps
    them from compiling one twice, as both did the controller at once before), and flies; the
    helper then goes on to the other width, which is not counted.  Real processes: a hook logs
    each process's compiles."""
    import contextlib
    import os
    import signal
    import subprocess
    import sys
    import time

    from processes import env

    hook, log = tmp_path / "hook", tmp_path / "log"
    hook.mkdir()
    log.mkdir()
    (hook / "sitecustomize.py").write_text(_HOOK)
    e = env()
    e.update(PYTHONPATH=str(hook) + os.pathsep + e["PYTHONPATH"], LEAF_LOG=str(log),
             TILTCOPTER_CACHE_DIR=str(tmp_path / "cache"), NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    e.pop("TILTCOPTER_HELPER", None)
    code = ("import os, tiltcopter as tc; r = tc.simulate(tc.Vehicle.from_preset('double-tilt'), 0.05, "
            "reference=[0, 0, 1, 0, 0, 0, 1]); print(os.getpid(), int(r.status[0]))")
    main = None
    try:
        done = subprocess.run([sys.executable, "-c", code], env=e, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
        main, status = done.stdout.split()[-2:]
        assert status == str(int(k.FINISHED))
    finally:
        time.sleep(0.5)
        for f in log.glob("*.txt"):
            if f.stem != main:
                with contextlib.suppress(ProcessLookupError, PermissionError):  # gone already
                    os.killpg(int(f.stem), signal.SIGKILL)   # the helper, in a session of its own
    per = {}
    for f in log.glob("*.txt"):
        role = "main" if f.stem == main else "helper"
        for ln in f.read_text().splitlines():
            name, C = ln.split()
            if C == "1":
                per.setdefault(name, []).append(role)
    assert sorted(per) == sorted(k.LEAVES), per
    assert all(len(v) == 1 for v in per.values()), per
    roles = [v[0] for v in per.values()]
    assert "main" in roles and "helper" in roles, per
