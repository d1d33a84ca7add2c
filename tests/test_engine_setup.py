"""Engine set-up and random draws: the draws' branch-free log and cos against libm, the draws
against Box-Muller in libm's functions, the loop's vectorised draws equal to the scalar definition
bit for bit, grouped packing equal to packing each vehicle alone."""

import math

import numpy as np
import pytest

from tiltcopter import Vehicle
from tiltcopter.control.config import AllocationConfig, ControllerConfig
from tiltcopter.engine import kernels as k
from tiltcopter.engine.batch import group_vehicles, initial_states, pack_parameters, vehicle_row, widen
from tiltcopter.engine.random import (cos_turn, log_unit, normals, normals_nb, normals_of, normals_of_nb, sin_turn,
                                      stream_key, stream_keys)
from tiltcopter.engine.reference import initial_plant_state
from tiltcopter.plant.wind import Wind, wind_filter

V = Vehicle.from_preset("double-tilt")


def test_log_and_cos_within_one_ulp_of_libm():
    """The draws' own log, cos and sin (fused multiply-adds, no libm) against libm: within one ulp,
    powers of two and 1 included, quarter turns exact."""
    rng = np.random.default_rng(1)
    x = np.concatenate([(rng.integers(0, 2 ** 53, 50000) + 0.5) * 2.0 ** -53, 2.0 ** -rng.uniform(0, 54, 20000),
                        [2.0 ** -54, 0.5, math.sqrt(0.5), 1 - 2.0 ** -53], 2.0 ** -np.arange(64.0),
                        2.0 ** -np.arange(1.0, 64.0) * 1.5, [2.0 ** -63 * (1 + 2.0 ** -52)]])
    ref = np.log(x)
    assert np.all(np.abs(log_unit(x) - ref) <= np.spacing(np.abs(ref)))
    assert log_unit(np.array([1.0]))[0] == 0.0 and log_unit(np.array([0.5]))[0] == -math.log(2.0)
    u = np.concatenate([rng.integers(0, 2 ** 53, 50000) * 2.0 ** -53, [0.0, 0.125, 0.25, 0.5, 0.75]])
    # libm's cos(2 pi u) rounds 2 pi u first, so allow its error in the argument too
    assert np.max(np.abs(cos_turn(u) - np.cos(2 * np.pi * u))) < 1e-15
    assert np.max(np.abs(sin_turn(u) - np.sin(2 * np.pi * u))) < 1e-15
    # the reduction in turns is exact: quarter turns give exact values
    assert cos_turn(np.array([0.0, 0.25, 0.5, 0.75])).tolist() == [1.0, 0.0, -1.0, 0.0]
    assert sin_turn(np.array([0.0, 0.25, 0.5, 0.75])).tolist() == [0.0, 1.0, 0.0, -1.0]


def test_draws_are_the_compiled_definition_and_are_standard_normal():
    """``normals`` (the NumPy reference's and the set-up's draws) is the compiled scalar
    definition, ``normal``, bit for bit, and the numbers are standard normal."""
    key = stream_key(7, 1)
    a = normals(key, 1000, 40000)
    b = np.empty(40000)
    normals_nb(np.uint64(key), 1000, b)
    assert np.array_equal(a, b)
    # Box-Muller of the same uniforms in libm's log, sqrt, cos and sin: within a few ulp
    from tiltcopter.engine.random import _G, _mix
    m = np.arange(500, 20500, dtype=np.uint64)
    with np.errstate(over="ignore"):
        h1 = _mix(np.uint64(key) + (np.uint64(2) * m + np.uint64(1)) * np.uint64(_G))
        h2 = _mix(np.uint64(key) + (np.uint64(2) * m + np.uint64(2)) * np.uint64(_G))
    u1 = ((h1 >> np.uint64(11)).astype(float) + 0.5) * 2.0 ** -53
    u2 = (h2 >> np.uint64(11)).astype(float) * 2.0 ** -53
    r = np.sqrt(-2.0 * np.log(u1))
    for got, want in ((a[0::2], r * np.cos(2 * np.pi * u2)), (a[1::2], r * np.sin(2 * np.pi * u2))):
        assert np.max(np.abs(got - want) / np.maximum(r, 1.0)) < 4e-15
    # mean, variance and the tails of a standard normal (4-sigma bounds on the estimators)
    n = a.size
    assert abs(a.mean()) < 4 / np.sqrt(n) and abs(a.var() - 1) < 4 * np.sqrt(2 / n)
    p = np.mean(np.abs(a) > 2.0)
    assert abs(p - 0.0455003) < 4 * np.sqrt(0.0455 * (1 - 0.0455) / n)
    assert abs(np.mean(a ** 4) - 3) < 4 * np.sqrt(96 / n)
    # the two numbers of a Box-Muller pair (draws 2m, 2m + 1) are uncorrelated, also in their squares
    even, odd = a[0::2], a[1::2]
    assert abs(np.mean(even * odd)) < 4 / np.sqrt(n / 2)
    assert abs(np.corrcoef(even ** 2, odd ** 2)[0, 1]) < 4 / np.sqrt(n / 2)
    # an odd start gives the same numbers
    np.testing.assert_array_equal(normals(key, 1001, 7), a[1:8])


def test_vectorised_keys_and_draws_equal_the_scalar_ones():
    seeds = np.array([0, 3, 2 ** 40 + 5])
    for s in range(3):
        assert stream_keys(seeds, s).tolist() == [stream_key(int(x), s) for x in seeds]
    keys = stream_keys(seeds, 2)
    many = normals_of(keys, 5, 7)
    for j, kk in enumerate(keys):
        assert np.array_equal(many[j], normals(int(kk), 5, 7))
    compiled = np.empty((3, 7))
    normals_of_nb(keys, 5, compiled)
    assert np.array_equal(compiled, many)


def test_grouped_packing_and_initial_states_equal_each_vehicle_alone():
    masses = np.linspace(0.8, 1.2, 7)
    shared = [V.model_copy(update={"body": V.body.model_copy(update={"mass": m, "inertia": (
        (0.01 * m, 0.0, 0.0), (0.0, 0.011, 1e-4), (0.0, 1e-4, 0.018))})}) for m in masses]
    other = V.replace(arms__rotor__k=9e-6)
    vs = shared + [V.replace(body__mass=1.05), other, shared[2]]
    reps, group = group_vehicles(vs)
    assert len(reps) == 2 and group[len(shared) + 1] == 1 and np.all(np.delete(group, len(shared) + 1) == 0)
    reps, group = group_vehicles(shared)      # a sweep over bodies alone: one group without comparing
    assert len(reps) == 1 and reps[0] is shared[0] and not group.any()
    one = ControllerConfig.for_vehicle(V, allocation=AllocationConfig(method="exact"))
    kw = dict(gyroscopic=False, sensors=True, noise=True, wind_filter=wind_filter(Wind(), 1e-3))
    for batch, cfgs in ((vs, [ControllerConfig.for_vehicle(v, allocation=AllocationConfig(method="exact")) for v in vs]),
                        (shared, [one] * len(shared))):
        rows = pack_parameters(batch, cfgs, **kw)
        X0 = np.tile(np.r_[0.0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0], (len(batch), 1))
        X0[:, 0] = np.arange(len(batch))
        z0, held = initial_states(batch, X0)
        for b, v in enumerate(batch):
            assert np.array_equal(rows[b], widen(vehicle_row(v, cfgs[b], **kw)[None], k.NV, v.n_arms)[0])
            z, h = initial_plant_state(v, X0[b])
            assert np.array_equal(z0[b], z) and np.array_equal(held[b], h)


def test_packing_kept_across_runs_takes_each_runs_wind_and_flags():
    """Rows kept across calls for the same vehicle and config objects: a second run with another
    wind or other flags packs what ``vehicle_row`` gives for it, and another config its own gains."""
    cfg = ControllerConfig.for_vehicle(V, allocation=AllocationConfig(method="exact"))
    slow = cfg.model_copy(update={"lead_time": 0.0})
    for wind, noise, c in ((Wind(), True, cfg), (Wind(mean_W=(3.0, -1.0, 0.0), turbulence="dryden"), True, cfg),
                           (Wind(), False, cfg), (Wind(), True, slow)):
        kw = dict(gyroscopic=True, sensors=True, noise=noise, wind_filter=wind_filter(wind, 1e-3))
        assert np.array_equal(pack_parameters([V, V], [c, c], **kw)[1], widen(vehicle_row(V, c, **kw)[None], k.NV, V.n_arms)[0])


@pytest.mark.parametrize("C", [1, 8])
def test_sensor_draws_in_the_loop_are_the_definitions_bits(C):
    """The 12 normals of an IMU sample and the 3 of a pose sample's position that ``sense`` draws
    (one vehicle: the pairs of 8 samples at once, whatever order the samples come in; a chunk:
    across vehicles, in vector lanes) are ``normals``' bit for bit: the polynomials' fused
    multiply-adds are explicit, never LLVM's contraction by context."""
    from tiltcopter.engine import kernels as k
    from tiltcopter.engine.batch import tag_of

    N, D = 4, 15
    seeds = np.arange(C) + 5
    keys = [stream_keys(seeds, j) for j in range(3)]
    KEY = np.concatenate(keys)
    Z = np.zeros((13 + 6 * N) * C)
    P = np.zeros((k.NV + k.NR * N) * C)
    P[k.V_SIGP * C:(k.V_SIGP + 1) * C] = 1.0      # the position sample is the draw itself
    Y = np.zeros(k.y_fields(D) * C)
    RING = np.zeros(7 * (D + 1) * C)
    BIAS = np.zeros(k.bias_fields(C) * C)
    if C == 1:
        BIAS[[k.BIAS_IMU_AT, k.BIAS_POSE_AT]] = -1.0
    for kk in (13, 14, 0, 8, 7, 21, 22):          # out of order and across blocks of 8
        k.sense_serial(tag_of(C, N), kk, Z[None], P[None], Y[None], BIAS[None], RING[None], KEY[None], D, 1, 1, 0.01)
        for b in range(C):
            for got, want in ((BIAS[(6 + np.arange(12)) * C + b], normals(int(keys[0][b]), 6 + 12 * kk, 12)),
                              (Y[np.arange(3) * C + b], normals(int(keys[1][b]), 6 * kk, 3))):
                assert np.array_equal(got, want)


def _normalise_pairs(tag, Z):
    C = len(tag[0])
    for b in range(C):
        x, y = Z[b], Z[C + b]
        s = 1.0 / math.sqrt(x * x + y * y)
        Z[b], Z[C + b] = x * s, y * s


def test_chunk_kernels_are_slp_vectorised_and_one_vehicle_kernels_are_not():
    """The kernels' compiler turns LLVM's SLP vectoriser on for a chunk (``C > 1``): a loop
    across the chunk short enough to be unrolled in full (a normalisation) becomes vector
    square roots; for one vehicle it stays off, and Numba's own setting is left as it was."""
    import numba as nb
    from numba.core import config as nb_config
    from tiltcopter.engine import kernels as k
    from tiltcopter.engine.batch import tag_of
    before = nb_config.SLP_VECTORIZE
    f = nb.njit(error_model="numpy", pipeline_class=k._Compiler)(_normalise_pairs)
    ir = {}
    for C in (1, 8):
        Z = np.arange(1.0, 2 * C + 1)
        f(tag_of(C, 4), Z)      # the shape tag simulate passes
        assert np.allclose(Z[:C] ** 2 + Z[C:] ** 2, 1.0)
        ir[C] = f.inspect_llvm(f.signatures[-1])
    assert "x double> @llvm.sqrt" in ir[8]
    assert "x double> @llvm.sqrt" not in ir[1]
    assert nb_config.SLP_VECTORIZE == before


def test_a_chunk_helper_with_a_loop_compiles_as_a_chunk_kernel():
    """``plant._trig`` (the servo angles' sines and cosines, inlined in ``derivative``) takes the
    ``tag``, so it is optimised as a chunk's kernel before it is inlined: its loop across 8
    vehicles in 8-wide vectors, no gathers.  Compiled with C an integer it came out vectorised
    across the rotors, 4 wide, by gathers, and stayed so inlined."""
    import numba as nb
    from tiltcopter.engine.batch import tag_of
    from tiltcopter.engine.kernels import plant
    from tiltcopter.engine.kernels.mathlib import sincos_array

    d = plant._trig
    opts = {o: v for o, v in d.targetoptions.items() if o not in ("cache", "nopython")}
    f = nb.njit(pipeline_class=d._compiler.pipeline_class, **opts)(d.py_func)      # a fresh compile
    C, N, NA = 8, 8, 3
    rng = np.random.default_rng(3)
    Z = rng.uniform(-3, 3, (13 + 6 * N) * C)
    FR = np.zeros(k.fr_fields(N, C))
    o = 26
    f(tag_of(C, NA), NA, Z, FR, o)
    for i in range(NA):
        for s, f0 in ((0, 13), (2, 13 + 2 * N)):
            x = Z[(f0 + i) * C:(f0 + i + 1) * C]
            sn, cs = np.empty(C), np.empty(C)
            sincos_array(x, sn, cs)
            assert np.array_equal(FR[o + (s * N + i) * C:o + (s * N + i + 1) * C], sn)
            assert np.array_equal(FR[o + ((s + 1) * N + i) * C:o + ((s + 1) * N + i + 1) * C], cs)
    ir = f.inspect_llvm(f.signatures[0])
    assert "<8 x double>" in ir and "<4 x double>" not in ir and "masked.gather" not in ir


def _lanes_twice(tag):
    return 2 * k._opaque(len(tag[0]))


def test_opaque_hides_a_chunk_width_from_llvm_and_keeps_its_value():
    """``_opaque(C)`` is C at run time, but LLVM cannot fold it (the bound that keeps ``sense``'s
    and ``estimate``'s loops across a chunk from being unrolled in full): the optimised IR still
    computes ``2 C`` from the inline asm, where the constant C folds to 16."""
    import numba as nb
    from tiltcopter.engine.batch import tag_of

    def folded(tag):
        return 2 * len(tag[0])
    ir = {}
    for name, fn in (("opaque", _lanes_twice), ("constant", folded)):
        f = nb.njit(error_model="numpy", pipeline_class=k._Compiler)(fn)
        assert f(tag_of(8, 4)) == 16
        ir[name] = f.inspect_llvm(f.signatures[0])
    assert "asm" in ir["opaque"] and "asm" not in ir["constant"]


def test_a_repeated_small_run_kept_in_memory_flies_as_a_fresh_one():
    """A small batch's set-up is kept for the next run of the same objects (``IdentityMemo``).
    A repeat must fly bit for bit as a copy of the vehicle that nothing was kept for, though the
    first run's fault rewrote its (copied) motor parameters in the kernels; and a repeat at
    another start, with wind, or with other flags must fly as that run does fresh."""
    import tiltcopter as tc
    from tiltcopter.plant.faults import Fault

    ref = [0.2, 0.0, 0.1, 0, 0, 0, 1]
    fault = [Fault(rotor=1, time=0.05, kind="brake")]
    x1 = np.r_[0.0, 0, 0.5, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0]
    gusty = Wind(mean_W=(2.0, 1.0, 0.0), turbulence="dryden")
    cases = [dict(faults=fault), dict(faults=fault), dict(x0=x1), dict(wind=gusty), dict(noise=False, gyroscopic=False)]
    for kw in cases:
        kept = tc.simulate(V, 0.15, reference=ref, log_rate=1000, **kw)
        fresh = tc.simulate(V.model_copy(), 0.15, reference=ref, log_rate=1000, **kw)
        for name in ("state", "servo", "motor", "commands", "measurement", "wrench"):
            assert np.array_equal(getattr(kept, name), getattr(fresh, name), equal_nan=True), (kw, name)
    braked = tc.simulate(V, 0.15, reference=ref, log_rate=1000, faults=fault)
    healthy = tc.simulate(V, 0.15, reference=ref, log_rate=1000)
    assert braked.motor[0, -1, 1] < 0.5 * healthy.motor[0, -1, 1]    # the fault is flown, not kept from a run


def test_every_array_a_chunks_kernels_get_starts_at_a_cache_line(monkeypatch):
    """Unaligned, each 512-bit load and store of a chunk's field spans two cache lines; a small
    batch's kept rows (a copy on each hit) and a large batch's fresh ones are both aligned."""
    from tiltcopter import simulate
    from tiltcopter.engine.batch import ALIGN, aligned, aligned_empty

    seen = []
    orig = k.run_serial

    def spy(tag, *a):
        seen.append([x for x in a[:10]])
        return orig(tag, *a)
    monkeypatch.setattr(k, "run_serial", spy)
    vs = [V.replace(body__mass=m) for m in np.linspace(0.9, 1.1, 16)]
    ref = [0.5, -0.2, 1.0, 0, 0, 0, 1]
    first = simulate(vs, 0.02, reference=ref)
    again = simulate(vs, 0.02, reference=ref)          # the kept rows, copied
    assert len(seen) == 2 and np.array_equal(first.state, again.state)
    for arrays in seen:
        for a in arrays:
            assert a.flags.c_contiguous and a.ctypes.data % ALIGN == 0
    x = np.arange(30.0).reshape(5, 6)[:, 1:]          # not contiguous
    y = aligned(x)
    assert y.ctypes.data % ALIGN == 0 and np.array_equal(x, y) and aligned(y) is y
    assert aligned_empty((3, 7), np.uint64).ctypes.data % ALIGN == 0
