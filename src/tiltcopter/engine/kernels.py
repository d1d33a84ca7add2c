"""Compiled kernels of the closed loop, laid out structure-of-arrays across vehicles.

Every kernel is the twin of the NumPy reference loop ``tiltcopter.engine.reference`` (which
names the plant and control functions it composes).  A batch is cut into chunks of ``C``
vehicles.  Every per-chunk array is flat and field-major: field ``f`` of vehicle ``b``
(0 <= b < C) lives at ``f * C + b``; rotor field ``f`` of rotor ``i`` is field ``f * N + i``
of its block.  Both reach the kernels in ``tag = ((0,) * C, N)``: ``C`` as the length of a tuple,
a compile-time constant (1 or 8: for ``C = 8`` the innermost loops run across vehicles and
vectorise, for ``C = 1`` the same code is a scalar loop), ``N`` as a run-time integer, so that
one set of kernels per chunk width serves every arm count.  The arithmetic is IEEE's, without
fast-math, and every decision between two ways of computing a value is taken per vehicle: a
vehicle's results are the same bits in either kernel set, at any place in any batch.

Helpers are compiled with Numba's ``forceinline`` (LLVM's ``alwaysinline``): LLVM inlines them
into the loops, where Numba's own ``inline="always"`` copied and re-typed their IR at every call
site (most of the compile time).

Per chunk: ``Z`` plant state (13 + 6N fields: rigid body, then per rotor alpha, alpha_dot,
beta, beta_dot, omega, current), ``U`` held inputs (4N + 3: alpha_cmd, beta_cmd, omega_ref,
voltage, wind_W), ``P`` parameters (NV vehicle fields, then NR rotor fields per rotor), ``S``
controller state (30: the PIDs' 18, then the disturbance observer's ``d_W``, ``d_M``, the body
rate and the body torque of the last update, 3 each), ``Y`` measurement (16: p, q, gyro, accel, v_hat_W; then p of the previous
pose sample, 3; then the estimator's state, ``y_fields(D)`` in all), ``BIAS`` IMU biases (6),
then the IMU sample's 12 normals, 16 scratch and for one vehicle a block of draws
(``bias_fields(C)``), ``XW`` turbulence state (5), ``RING`` the last ``D + 1`` poses (7 each),
``KEY`` the vehicles' random streams (uint64, 3).
"""

from __future__ import annotations

import math

import llvmlite.binding as ll
from llvmlite import ir
import numba as nb
import numpy as np
from numba.core import config as nb_config
from numba.core import cgutils, types
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array
from numba.core.compiler import CompilerBase, DefaultPassBuilder
from numba.core.compiler_machinery import register_pass
from numba.core.lowering import Lower
from numba.core.typed_passes import NativeLowering

from ..control import allocation as _alloc
from ..control.allocation import LG_AFIX, LG_AMAX, LG_AMIN, LG_ATILT, LG_BFIX, LG_BMAX, LG_BMIN, LG_BTILT, LG_C, \
    LG_E, LG_NE, LG_RBA, LG_RHO, LG_TMAX, LG_TMIN, NLG
from .random import cos_tail_nb, normal, normal_pair, sin_tail_nb


def _chunk_width(args) -> int:
    """``C`` of a kernel whose first argument is the ``tag``, else 1."""
    t = args[0] if args else None
    if isinstance(t, types.BaseTuple) and len(t) in (2, 3) and isinstance(t[0], types.BaseTuple):
        return len(t[0])
    return 1


# On AVX-512 CPUs LLVM's tuning prefers 256-bit vectors; the loops across a chunk's vehicles run
# about 30 % faster at the full 512-bit width.  The preference is set on the engine's own
# functions (LLVM's "prefer-vector-width" function attribute), not on Numba's process-wide target.
_WIDE: list = []


def _wide() -> bool:
    """The host has AVX-512 (read once, when the first kernel compiles: LLVM is set up by then)."""
    if not _WIDE:
        _WIDE.append("+avx512f" in ll.get_host_cpu_features().flatten().split(","))
    return _WIDE[0]


_COMPILING: list = []    # the chunk width of each kernel being compiled (callees on top)


class _Lower(Lower):
    """Numba's lowering, with the engine's function attributes: a chunk's kernels prefer 512-bit
    vectors (a vector of 8 vehicles); one vehicle's keep LLVM's choice (256 bits), with which its
    loops across a few rotors run 10 % faster (paired runs) than with 8-wide masked vectors."""

    def pre_lower(self):
        super().pre_lower()
        if _wide() and _COMPILING and _COMPILING[-1] > 1:
            # llvmlite knows no string attributes; LLVM's IR parser reads them in this place
            set.add(self.builder.function.attributes, '"prefer-vector-width"="512"')


@register_pass(mutates_CFG=True, analysis_only=False)
class _NativeLowering(NativeLowering):
    _name = "tiltcopter_native_lowering"

    @property
    def lowering_class(self):
        return _Lower


class _Compiler(CompilerBase):
    """Numba's nopython pipeline for the engine's kernels, with settings scoped to them: the
    function attributes of ``_Lower``, and while a kernel compiles LLVM's SLP vectoriser on for a
    chunk's kernels (``C > 1``), restored after.

    Numba leaves the SLP vectoriser off by default.  LLVM unrolls a loop across a chunk's vehicles
    in full when its body is short (a few operations times C = 8: a quaternion's normalisation,
    the sums over rotors, the accelerometer) before the loop vectoriser sees it, and without SLP
    those copies stay scalar: with it a chunk's step is 7-11 % faster.  For one vehicle it packs
    a vehicle's three components into vectors and shuffles them: slower, so it stays off there
    (and for kernels without a ``tag``)."""

    def define_pipelines(self):
        pm = DefaultPassBuilder.define_nopython_pipeline(self.state)
        pm.passes = [(_NativeLowering if p is NativeLowering else p, d) for p, d in pm.passes]
        return [pm]

    def _compile_core(self):
        old = nb_config.SLP_VECTORIZE
        C = _chunk_width(self.state.args)
        nb_config.SLP_VECTORIZE = 1 if C > 1 else 0
        _COMPILING.append(C)
        try:
            return super()._compile_core()
        finally:
            _COMPILING.pop()
            nb_config.SLP_VECTORIZE = old


@intrinsic
def _at(typingctx, arr, off):
    """``arr[off:]`` of a 1-D array for an ``off`` known non-negative, read only, without Numba's
    wraparound of negative starts: an in-bounds pointer offset, so that LLVM sees affine
    addresses (a slice's select made one vehicle's loads across rotors gathers).  The view takes
    no reference: for kernels compiled without reference counting.  Stores through such views
    were lost in the chunk kernels (not understood): stores at a rotor's slot go through ``_st``."""
    if not (isinstance(arr, types.Array) and arr.ndim == 1 and isinstance(off, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        a, o = args
        aryty = signature.args[0]
        src = make_array(aryty)(context, builder, a)
        out = make_array(aryty)(context, builder)
        o = context.cast(builder, o, signature.args[1], types.intp)
        n = builder.sub(builder.extract_value(src.shape, 0), o)
        populate_array(out, data=builder.gep(src.data, [o], inbounds=True), shape=cgutils.pack_array(builder, [n]),
                       strides=src.strides, itemsize=src.itemsize, meminfo=src.meminfo, parent=src.parent)
        return out._getvalue()
    return arr(arr, off), codegen


@intrinsic
def _st(typingctx, arr, idx, val):
    """``arr[idx] = val`` for an ``idx`` known in bounds and non-negative: a store at an in-bounds
    pointer offset, without the wraparound of negative indices (whose select made the addresses
    of one vehicle's stores across rotors non-affine, so that the loop stayed scalar)."""
    if not (isinstance(arr, types.Array) and arr.ndim == 1 and isinstance(idx, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        a, i, v = args
        src = make_array(signature.args[0])(context, builder, a)
        i = context.cast(builder, i, signature.args[1], types.intp)
        v = context.cast(builder, v, signature.args[2], signature.args[0].dtype)
        builder.store(v, builder.gep(src.data, [i], inbounds=True))
        return context.get_dummy_value()
    return types.none(arr, idx, val), codegen


@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (LLVM's ``fma``): one instruction on FMA hardware and the same
    bits in scalar code and in every vector lane, where contraction is LLVM's choice by context."""
    if not all(isinstance(x, (types.Float, types.Integer)) for x in (a, b, c)):
        return None

    def codegen(context, builder, signature, args):
        f8 = types.float64
        v = [context.cast(builder, x, t, f8) for x, t in zip(args, signature.args)]
        d = context.get_value_type(f8)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]), "llvm.fma.f64")
        return builder.call(fn, v)
    return types.float64(a, b, c), codegen


PLUG_ARRAYS = 6


@intrinsic
def _plug(typingctx, addr, na, a1, a2, a3, a4, a5, a6):
    """Call the plug-in kernel at address ``addr`` (``engine.plugins``: a feature off the default
    path, compiled on first use) with the arm count and six arrays, each as its data pointer and
    length.  The loop's own compile then leaves the feature out: its code is not typed, lowered
    or optimised again inside every kernel that reaches it.  Address 0 (the plug-in not compiled)
    calls nothing: the Python side (``simulate``) fills in every plug-in a flight's mode needs."""
    arrs = (a1, a2, a3, a4, a5, a6)
    if not (isinstance(addr, types.Integer) and isinstance(na, types.Integer)
            and all(isinstance(a, types.Array) for a in arrs)):
        return None

    def codegen(context, builder, signature, args):
        i8p, i64 = ir.IntType(8).as_pointer(), ir.IntType(64)
        fnty = ir.FunctionType(ir.VoidType(), [i64] + [i8p, i64] * PLUG_ARRAYS)
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        call = [args[1]]
        for ty, val in zip(signature.args[2:], args[2:]):
            ary = make_array(ty)(context, builder, val)
            call += [builder.bitcast(ary.data, i8p), ary.nitems]
        # no plug-in (address 0): nothing, where a call would end the process
        with builder.if_then(builder.icmp_unsigned("!=", args[0], ir.Constant(i64, 0))):
            builder.call(fn, call)
        return context.get_dummy_value()
    return types.none(addr, na, *arrs), codegen


# The loop's leaf kernels, called by the address of their compiled code (``opt[OPT_LEAF + j]``
# for the j-th name; ``engine.compiling.leaf_addresses``), in this order
LEAVES = ("chunk_mode", "apply_faults", "wind_set", "sense", "estimate", "detect_faults", "allocate_chunk",
          "control_update", "derivative", "sense_after", "true_measurement", "rk4_step", "wind_advance",
          "_check_exit")
OPT_LEAF = 13
L_CHUNK_MODE = OPT_LEAF + 0
L_APPLY_FAULTS = OPT_LEAF + 1
L_WIND_SET = OPT_LEAF + 2
L_SENSE = OPT_LEAF + 3
L_ESTIMATE = OPT_LEAF + 4
L_DETECT_FAULTS = OPT_LEAF + 5
L_ALLOCATE_CHUNK = OPT_LEAF + 6
L_CONTROL_UPDATE = OPT_LEAF + 7
L_DERIVATIVE = OPT_LEAF + 8
L_SENSE_AFTER = OPT_LEAF + 9
L_TRUE_MEASUREMENT = OPT_LEAF + 10
L_RK4_STEP = OPT_LEAF + 11
L_WIND_ADVANCE = OPT_LEAF + 12
L_CHECK_EXIT = OPT_LEAF + 13
TYPED: dict = {}    # leaf name -> the argument types its callers passed (each a compiled signature)


def _by_address(disp):
    """An intrinsic ``call(addr, *args)`` that calls the compiled ``disp`` for the types of
    ``args`` at address ``addr`` (Numba's calling convention, an error status passed on),
    instead of a call that links ``disp``'s code into the caller: Numba links a callee's whole
    module into each caller and optimises and generates machine code for it again there, and the
    loop's two levels above the leaves did so for all of them (11 of a first flight's 29 s).
    Typing the call compiles (or loads) ``disp`` for those types, and they are recorded in
    ``TYPED``; the address must be that compiled signature's (``compiling.leaf_addresses``)."""
    name = disp.py_func.__name__

    @intrinsic
    def call(typingctx, addr, *args):
        if not isinstance(addr, types.Integer):
            return None
        sig = typingctx.resolve_function_type(types.Dispatcher(disp), args, {})
        if sig is None:
            return None
        TYPED.setdefault(name, set()).add(tuple(sig.args))

        def codegen(context, builder, signature, cargs):
            fnty = context.call_conv.get_function_type(sig.return_type, sig.args)
            fn = builder.inttoptr(cargs[0], fnty.as_pointer())
            vals = [context.cast(builder, v, a, t)
                    for v, a, t in zip(cgutils.unpack_tuple(builder, cargs[1]), args, sig.args)]
            status, out = context.call_conv.call_function(builder, fn, sig.return_type, sig.args, vals)
            with cgutils.if_unlikely(builder, status.is_error):
                context.call_conv.return_status_propagate(builder, status)
            return out
        # star arguments arrive as one tuple that counts no references (a tuple written out in
        # the call would count each array's, atomically: 170 ns a call of 13 arrays)
        return sig.return_type(addr, types.StarArgTuple.from_types(args)), codegen
    call.__name__ = f"call_{name}"
    return call


# IEEE arithmetic, no fast-math licence at all (not even contraction into FMAs): a lane of a
# vectorised loop then computes exactly what the scalar code computes for the same vehicle, so a
# vehicle's results are the same bits alone (C = 1) and in a chunk (C = 8), whatever LLVM's
# vectorisers pack together.  Fused multiply-adds are written out (``_fma``) in the plant's hot
# expressions, where they are deterministic: 7-9 % of a step.
_OPT = dict(cache=True, error_model="numpy", boundscheck=False, pipeline_class=_Compiler)


class _NoAliasCompiler(_Compiler):
    """Numba's nopython pipeline with its ``noalias`` flag: every array argument's data is
    marked ``noalias`` for LLVM.  Without it each vectorised loop across vehicles first checks
    at run time whether its arrays overlap (hundreds of instructions per loop entry) and loads
    cannot move past stores; a chunk's step is 8-10 % faster.  Sound for the leaf kernels: no
    memory a leaf writes reaches it through two arguments (scratch passed twice is passed as
    disjoint slices), and a leaf counts no references (``_nrt=False``), so it writes no array's
    meminfo either."""

    def define_pipelines(self):
        self.state.flags.noalias = True
        return super().define_pipelines()


# kernels that allocate nothing are compiled without reference counting (Numba otherwise
# increments and decrements (atomically) the count of every array a kernel passes on to
# another, which cost a one-vehicle derivative a third of its time) and with noalias arguments
_LEAF = dict(_OPT, _nrt=False, pipeline_class=_NoAliasCompiler)

NX = 13
NPID = 36
NREF = 19          # p (3), v (3), a (3), q (4), omega (3), domega (3)
NWR = 6
NY = 19            # p_m 3, q_m 4, gyro 3, accel 3, v_hat_W 3, p_prev 3
# estimator state after NY (control.estimator): p 3, q 4, v_W 3, previous gyro 3, gyro bias 3,
# accel bias 3, 1 + the last step estimated, then a ring of D + 1 estimates (p, q, v_W: 10 each);
# Y's width is y_fields(D)
Y_EP, Y_EQ, Y_EV, Y_EW, Y_EBG, Y_EBA, Y_EK, Y_ERING = 19, 22, 26, 29, 32, 35, 38, 39


# a single vehicle's BIAS holds the pairs of 8 IMU samples (``sense``; 2 x 48 from field 34)
# and the index of their block (-1: none yet), then the pairs of 8 pose samples (2 x 24) and theirs
BIAS_IMU, BIAS_IMU_AT, BIAS_POSE, BIAS_POSE_AT = 34, 130, 131, 179


def bias_fields(C: int) -> int:
    """Fields of ``BIAS`` for a chunk of ``C``: biases, the sample's normals, scratch, and for one
    vehicle the blocks of draws."""
    return BIAS_POSE_AT + 1 if C == 1 else 34


def y_fields(D: int) -> int:
    """Fields of ``Y`` for a pose delay of ``D`` steps: the measurement, the estimator and its ring."""
    return Y_ERING + 10 * (D + 1)

NMEAS = 16

# vehicle fields
V_MASS, V_G, V_J, V_JINV, V_GYRO = 0, 1, 2, 11, 20
V_KP, V_KI, V_KD, V_TAU, V_IMAX = 21, 27, 33, 39, 45
V_WEIGHT = 51
V_DRAG = 52        # 3
V_NG, V_NA, V_PHIG, V_SG, V_PHIA, V_SA, V_SIGP, V_SIGQ = 55, 56, 57, 58, 59, 60, 61, 62
V_WMEAN = 63       # 3
V_PHI = 66         # 25
V_GAM = 91         # 25
V_RC = 116         # 15: R_WA C
V_SCALE = 131      # 1 / l_ref
# controller tracking terms and estimator (control.config): lead time (s), drag feed-forward
# flag, estimator flag, gains K_q, K_p, K_v, K_bg, K_ba
V_LEAD, V_DFF, V_EST, V_KQ, V_KPOS, V_KVEL, V_KBG, V_KBA = range(132, 140)
# plant aerodynamics: the plant's linear drag (3, N/(m/s); V_DRAG is the controller's
# feed-forward D, which a table vehicle keeps) and the offset of the vehicle's table in TAB (-1: none)
V_PDRAG, V_TAB = 140, 143
V_INVM = 144       # 1 / mass
# disturbance observer (control.config.DisturbanceConfig): on flag, filter coefficients a_F, a_M
V_DOB, V_DOBF, V_DOBM = 145, 146, 147
V_WRAMP = 148      # the mean wind's ramp time, s (0: none; plant.wind.Wind.ramp_time)
# aerodynamic moments (plant.aero): the rotors' drag lambda_1 and rolling moment mu_1, the
# linear drag's centre of pressure (3, m)
V_RDRAG, V_RROLL, V_CP = 149, 150, 151
# moving mass distribution (model.mass): the body's own part's first moment S_0 (3, kg m) and the
# moving parts' inertia about O at rest (6: xx, yy, zz, xy, xz, yz; J less it is the body part's)
V_S0, V_JPR = 154, 157
# the controller's feed-forward of the moving parts (ControllerConfig.parts_feedforward; with moving_mass)
V_PFF = 163
# a failed rotor (control.config.FaultConfig): the detector's speed deficit (rad/s, 0: none), the
# present-state allocation's flag, its priority weight and its turn weight
V_FDET, V_FPRES, V_FPW, V_FTURN = 164, 165, 166, 167
# and the attitude PIDs' kp, ki, kd and integral bound (3 each) once a rotor is out (control.pid.out_gain_arrays)
V_FKP, V_FKI, V_FKD, V_FIMAX = 168, 171, 174, 177
# the estimator's accelerometer-bias gain K_ba(t) = K_s + (K_ba - K_s) exp(-t / t_s): the settled
# gain K_s and t_s (s) (control.config.EstimatorConfig; K_s = K_ba without a schedule)
V_KBAS, V_KBAT = 180, 181
V_DOBA = 182       # the disturbance observer's actuator-shortfall filter coefficient a_A (1: none)
# once a rotor is out (control.config.FaultConfig.shortfall_time_constant): the shortfall's coefficient
# (1: V_DOBA kept), the torque the last present-state allocation was asked for (3) and its flag
V_FDOBA, V_FMD, V_FMDON = 183, 184, 187
NV = 188
# rotor fields
R_RBA, R_OFF, R_L, R_LP = 0, 9, 12, 15
R_K, R_B, R_IP, R_SPIN = 18, 19, 20, 21    # R_IP: the spinning inertia I_p + I_m (Rotor.spinning_inertia)
R_SA, R_SB = 22, 29    # servo: kind, w_c, w_n, zeta, rate, min, max
M_KIND, M_R, M_L, M_KT, M_KE, M_TC, M_CV, M_WS, M_J, M_VS, M_VMIN, M_KP, M_DYN, M_TUP, M_TDN, M_WMAX, M_WMIN = range(36, 53)
R_AK, R_ATILT, R_BTILT, R_AFIX, R_BFIX, R_AMIN, R_AMAX, R_BMIN, R_BMAX, R_BIDIR = range(53, 63)
R_E, R_PROJ, R_Y, R_RHO, R_C, R_WCOL = 63, 69, 78, 96, 99, 100
R_IA, R_IB = 101, 102  # servos' moving inertia about the alpha and beta axes, kg m^2
# reciprocals of R, J, L, tau_up, tau_down (0 where the parameter is 0): the derivative
# multiplies, as a division would cost more than the rest of the motor model
M_INVR, M_INVJ, M_INVL, M_INVTUP, M_INVTDN = range(103, 108)
R_TMAX = 108           # the allocators' thrust cap k w_max^2, N (RotorGeometry.thrust_max)
# the joints' moving parts (Joint.part, model.mass): alpha's and beta's mass, position in its
# link's frame (3) and principal inertia (3)
R_PAM, R_PAC, R_PAI, R_PBM, R_PBC, R_PBI = 109, 110, 113, 116, 117, 120
NR = 123

KIND_FIXED, KIND_ALPHA, KIND_BETA, KIND_BOTH = 0, 1, 2, 3
EXACT, PAPER = 0, 1
PLUG_PAPER = 11     # opt: the address of the paper allocator's plug-in (engine.plugins)
PLUG_FAULTS = 12    # opt: the address of the present-state allocation's plug-in (faults_update), 0: none
TAB_PLUGS = 4       # TAB's head: the addresses of the tables', the moving mass's and the aerodynamic moments' plug-ins
                    # and the rotors' torques' (``rotor_torques``, for the torque estimate)
RUNNING, FINISHED, DIVERGED, NON_FINITE, HIT_GROUND, LEFT_BOUNDS = 0, 1, 2, 3, 4, 5
TWO_PI = 2.0 * math.pi
INV_TWO_PI = 1.0 / TWO_PI
ANGLE_TOL = 1e-9
AXIS_TOL = 1e-12

# ---- sine and cosine that vectorise ----------------------------------------------------
# Cody-Waite reduction by pi/2 in three parts (exact products for |x| < 2^20 pi/2) and
# Taylor series on [-pi/4, pi/4] whose first omitted term is below 5e-17.
_PIO2_1 = 1.57079632673412561417e+00
_PIO2_2 = 6.07710050650619224932e-11
_PIO2_3 = 2.02226624871116645580e-21
_TWO_OVER_PI = 6.36619772367581382433e-01


@nb.njit(forceinline=True, **_OPT)
def sincos(x):
    """``(sin x, cos x)`` within 2 ulp of libm for ``|x| < 1e6`` rad; branch-free so it vectorises."""
    n = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_3
    z = r * r
    s = r + r * z * sin_tail_nb(z)
    c = 1.0 + z * cos_tail_nb(z)
    q = n - 4.0 * np.floor(n * 0.25)
    swap = (q == 1.0) | (q == 3.0)
    s_sign = -1.0 if q >= 2.0 else 1.0
    c_sign = -1.0 if (q == 1.0) | (q == 2.0) else 1.0
    sn = c if swap else s
    cn = s if swap else c
    return s_sign * sn, c_sign * cn


@nb.njit(forceinline=True, **_OPT)
def _sincos_small(d):
    """``(sin d, cos d)`` for ``|d| <= SMALL_TURN`` by Taylor series (truncation below 3e-18):
    the few multiply-adds of an RK4 stage's servo-angle increment."""
    z = d * d
    ps = _fma(z, _fma(z, _fma(z, _fma(z, -1.0 / 39916800, 1.0 / 362880), -1.0 / 5040), 1.0 / 120), -1.0 / 6)
    pc = _fma(z, _fma(z, _fma(z, _fma(z, _fma(z, 1.0 / 479001600, -1.0 / 3628800), 1.0 / 40320), -1.0 / 720),
                      1.0 / 24), -0.5)
    return _fma(d * z, ps, d), _fma(z, pc, 1.0)


SMALL_TURN = 0.25


# atan on [0, 1] (Cephes atan: x + x z P(z) / Q(z) on [0, 0.66], (x - 1) / (x + 1) above)
_AP = (-8.750608600031904122785e-01, -1.615753718733365076637e+01, -7.500855792314704667340e+01,
       -1.228866684490136173410e+02, -6.485021904942025371773e+01)
_AQ = (2.485846490142306297962e+01, 1.650270098316988542046e+02, 4.328810604912902668951e+02,
       4.853903996359136964868e+02, 1.945506571482613964425e+02)
_MOREBITS = 6.123233995736765886130e-17


@nb.njit(forceinline=True, **_OPT)
def atan2v(y, x):
    """``atan2(y, x)`` within 2 ulp of libm for finite ``x, y``; branch-free so it vectorises
    (``atan2v(0, 0) = 0``, signed like ``y``)."""
    ax = abs(x)
    ay = abs(y)
    hi = max(ax, ay)
    t = min(ax, ay) / hi if hi > 0.0 else 0.0
    big = t > 0.66
    u = (t - 1.0) / (t + 1.0) if big else t
    z = u * u
    num = (((_AP[0] * z + _AP[1]) * z + _AP[2]) * z + _AP[3]) * z + _AP[4]
    den = ((((z + _AQ[0]) * z + _AQ[1]) * z + _AQ[2]) * z + _AQ[3]) * z + _AQ[4]
    r = u + u * (z * num / den)
    r = (0.25 * math.pi + (r + 0.5 * _MOREBITS)) if big else r
    r = (0.5 * math.pi - r) if ay > ax else r
    r = (math.pi - r) if math.copysign(1.0, x) < 0.0 else r
    return math.copysign(r, y)


@nb.njit(**_OPT)
def atan2_array(y, x, out):
    """``out[:] = atan2v(y, x)`` (for tests)."""
    for j in range(x.shape[0]):
        out[j] = atan2v(y[j], x[j])


@nb.njit(**_OPT)
def sincos_array(x, s, c):
    """``s[:] = sin(x)``, ``c[:] = cos(x)`` with ``sincos`` (for tests)."""
    for j in range(x.shape[0]):
        s[j], c[j] = sincos(x[j])


@nb.njit(forceinline=True, **_OPT)
def _rot(qx, qy, qz, qw):
    """``R_WB`` of the unit quaternion ``q_WB`` (scalar last), row by row (9 scalars)."""
    return (1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw),
            2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw),
            2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy))


@nb.njit(forceinline=True, **_OPT)
def _clip(x, lo, hi):
    return min(max(x, lo), hi)


# ---- aerodynamic tables ----------------------------------------------------------------
# A table at offset o of TAB: TAB[o] = d (3 to 5 axes), TAB[o + 1 + m] = n_m (nodes of axis m,
# m < 5), TAB[o + 6 + m] = which configuration coordinate axis 3 + m reads (0 dx, 1 dy), then
# the d grids one after the other, then the values (n_0, ..., n_{d-1}, 6) in C order.
TAB_HEAD = 8


@nb.njit(**_LEAF)
def table_lookup(TAB, o, x, out, S):
    """``out`` (6,) = the table at offset ``o`` at coordinates ``x`` (d,): twin of
    ``plant.aero.interpolate_table`` (clamped multilinear).  ``S`` (15,) is scratch: each
    axis's cell, weight and stride."""
    d = int(TAB[o])
    jj = S[0:5]
    tt = S[5:10]
    stride = S[10:15]
    g = o + TAB_HEAD
    for m in range(d):
        n = int(TAB[o + 1 + m])
        xc = min(max(x[m], TAB[g]), TAB[g + n - 1])
        lo, hi = 0, n            # searchsorted(grid, xc, 'right'): the nodes <= xc
        while lo < hi:
            mid = (lo + hi) // 2
            if TAB[g + mid] <= xc:
                lo = mid + 1
            else:
                hi = mid
        j = min(max(lo - 1, 0), n - 2)
        jj[m] = float(j)
        tt[m] = (xc - TAB[g + j]) / (TAB[g + j + 1] - TAB[g + j])
        g += n
    stride[d - 1] = 6.0
    for m in range(d - 2, -1, -1):
        stride[m] = stride[m + 1] * TAB[o + 2 + m]
    for f in range(6):
        out[f] = 0.0
    for corner in range(1 << d):
        weight = 1.0
        idx = g
        for m in range(d):
            bit = (corner >> m) & 1
            weight = weight * (tt[m] if bit else 1.0 - tt[m])
            idx += int(jj[m] + bit) * int(stride[m])
        for f in range(6):
            out[f] += weight * TAB[idx + f]


@nb.njit(**_OPT)
def table_lookup_rows(TAB, o, X, out):
    """``table_lookup`` per row of ``X`` (n, d) into ``out`` (n, 6) (for tests)."""
    S = np.empty(15)
    for r in range(X.shape[0]):
        table_lookup(TAB, o, X[r], out[r], S)


@nb.njit(**_LEAF)
def table_add(tag, b, Z, P, U, TAB, WR, S):
    """Add vehicle ``b``'s table wrench at its airspeed ``v_B - R^T wind_W`` and configuration
    (``plant.aero.aero_configuration``: body x, y of the rotors' mean thrust direction) to ``WR``.
    ``S`` (26,) is scratch."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    o = int(P[V_TAB * C + b])
    qx, qy, qz, qw = Z[3 * C + b], Z[4 * C + b], Z[5 * C + b], Z[6 * C + b]
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = _rot(qx, qy, qz, qw)
    ux, uy, uz = U[(4 * N) * C + b], U[(4 * N + 1) * C + b], U[(4 * N + 2) * C + b]
    x = S[15:20]
    x[0] = Z[7 * C + b] - (R00 * ux + R10 * uy + R20 * uz)
    x[1] = Z[8 * C + b] - (R01 * ux + R11 * uy + R21 * uz)
    x[2] = Z[9 * C + b] - (R02 * ux + R12 * uy + R22 * uz)
    d = int(TAB[o])
    if d > 3:
        sx = 0.0
        sy = 0.0
        for i in range(NA):
            Zi, Pi = _at(Z, i * C), _at(P, i * C)  # views at the rotor's slot (``_rotor``)
            def p(f):
                return Pi[(NV + f * N) * C + b]
            sa, ca = sincos(Zi[(13) * C + b])
            sb, cb = sincos(Zi[(13 + 2 * N) * C + b])
            sx += p(R_RBA) * -cb + p(R_RBA + 1) * (ca * sb) + p(R_RBA + 2) * (sa * sb)
            sy += p(R_RBA + 3) * -cb + p(R_RBA + 4) * (ca * sb) + p(R_RBA + 5) * (sa * sb)
        for m in range(d - 3):
            x[3 + m] = sx / NA if TAB[o + 6 + m] == 0.0 else sy / NA
    out = S[20:26]
    table_lookup(TAB, o, x, out, S)
    for f in range(6):
        WR[f * C + b] += out[f]


@nb.njit(**_LEAF)
def tables_add(tag, Z, P, U, TAB, WR, S):
    """``table_add`` for the chunk's vehicles that have a table; ``S`` (26) is scratch."""
    C = len(tag[0])
    for b in range(C):
        if P[V_TAB * C + b] >= 0.0:
            table_add(tag, b, Z, P, U, TAB, WR, S)


# ---- plant ---------------------------------------------------------------------------
MODE_GYRO, MODE_REACT, MODE_LEAN, MODE_COULOMB, MODE_TABLES, MODE_NEAR = 1, 2, 4, 8, 16, 32
MODE_AERO = 64     # a vehicle with rotor drag, rolling moment or a centre of pressure off the centre of mass
MODE_MASS = 128    # the moving mass distribution (``moving_mass``, a plug-in); set by ``run_chunk``, clears MODE_REACT


@nb.njit(forceinline=True, cache=True)
def fr_fields(N, C):
    """Fields of ``derivative``'s scratch ``FR``: the motors' Coulomb friction (N C), the tables'
    scratch (26), then twice the servo angles' sines and cosines (4 N C each: sin alpha, cos
    alpha, sin beta, cos beta): at the step's state, kept for the later RK4 stages, and at a
    stage too far from it (``rk4_step``)."""
    return 9 * N * C + 26


@nb.njit(forceinline=True, cache=True)
def fw_fields(N, C):
    """Fields of ``derivative``'s scratch ``FW``: each rotor's wrench (6 N C), thrust direction and
    hub position (6 N C, for ``aero_add``), a vehicle's airspeed (3 C); once those are used, the
    moving mass distribution's scratch (``mm_fields``)."""
    return max(12 * N * C + 3 * C, 3 * C + MM_SUMS * (N if C == 1 else C))


@nb.njit(forceinline=True, cache=True)
def _fr_kept(N, C):
    """Offset in ``FR`` of the step's sines and cosines (``fr_fields``)."""
    return N * C + 26


@nb.njit(forceinline=True, cache=True)
def _fr_stage(N, C):
    """Offset in ``FR`` of a far stage's sines and cosines (``fr_fields``)."""
    return 5 * N * C + 26


@nb.njit(forceinline=True, **_LEAF)
def _trig(C, N, NA, Z, FR, o):
    """The servo angles' sines and cosines of ``Z`` into ``FR`` from offset ``o`` (``fr_fields``)."""
    for i in range(NA):
        Zi, f0 = _at(Z, i * C), o + i * C  # the rotor's slot (``_rotor``)
        for b in range(C):
            sa, ca = sincos(Zi[(13) * C + b])
            sb, cb = sincos(Zi[(13 + 2 * N) * C + b])
            _st(FR, f0 + b, sa)
            _st(FR, f0 + (N) * C + b, ca)
            _st(FR, f0 + (2 * N) * C + b, sb)
            _st(FR, f0 + (3 * N) * C + b, cb)




@nb.njit(**_LEAF)
def chunk_mode(tag, P, gyro_on, react_on, dt):
    """The ``mode`` bits of ``derivative`` and ``rk4_step`` for a chunk, found once per run: the
    gyroscopic and servo-reaction terms on; the lean rotor loop (every servo first order, every
    motor a DC motor with quasi-static current); a motor with Coulomb friction; a vehicle with a
    table; a vehicle with aerodynamic moments (rotor drag, rolling moment, centre of pressure); every servo's rate limit so low that no RK4 stage moves an angle by half of
    ``SMALL_TURN`` (a joint's rate is within its limit in every servo model)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    lean = True
    coulomb = False
    near = True
    for j in range(NA * C):
        lean &= ((P[(NV + R_SA * N) * C + j] == 1.0) & (P[(NV + R_SB * N) * C + j] == 1.0)
                 & (P[(NV + M_KIND * N) * C + j] == 1.0) & (P[(NV + M_DYN * N) * C + j] < 0.5))
        coulomb |= P[(NV + M_TC * N) * C + j] != 0.0
        for base in (R_SA, R_SB):
            near &= (P[(NV + base * N) * C + j] == 0.0) | (dt * P[(NV + (base + 4) * N) * C + j] <= 0.5 * SMALL_TURN)
    tabled = False
    aero = False
    for b in range(C):
        tabled |= P[V_TAB * C + b] >= 0.0
        for f in range(V_RDRAG, V_CP + 3):
            aero |= P[f * C + b] != 0.0
    return ((MODE_GYRO if gyro_on else 0) | (MODE_REACT if react_on else 0) | (MODE_LEAN if lean else 0)
            | (MODE_COULOMB if coulomb else 0) | (MODE_TABLES if tabled else 0) | (MODE_NEAR if near else 0)
            | (MODE_AERO if aero else 0))


@nb.njit(forceinline=True, **_LEAF)
def _geometry(Pq, j, N, C, sa, ca, sb, cb):
    """A rotor's geometry at its servo angles' sines and cosines, from its parameters at
    ``Pq[(NV + f N) C + j]`` (``_rotor``'s view and vehicle, or the whole ``P`` and slot ``j``):
    ``R_BA``'s first column ``e0``, ``g = ca e1 + sa e2``, ``h = sa e1 - ca e2`` (the servo
    reaction's beta axis), the thrust direction ``R_BA (-cb, ca sb, sa sb) = sb g - cb e0`` and the
    hub's position ``off + R_BA a = off + ax e0 + m2 g + m1 h``: Eqs. 7-9 regrouped, a third fewer
    operations."""
    def p(f):
        return Pq[(NV + f * N) * C + j]
    r00, r10, r20 = p(R_RBA), p(R_RBA + 3), p(R_RBA + 6)
    r01, r11, r21 = p(R_RBA + 1), p(R_RBA + 4), p(R_RBA + 7)
    r02, r12, r22 = p(R_RBA + 2), p(R_RBA + 5), p(R_RBA + 8)
    gx, gy, gz = _fma(ca, r01, sa * r02), _fma(ca, r11, sa * r12), _fma(ca, r21, sa * r22)
    hx, hy, hz = _fma(sa, r01, -(ca * r02)), _fma(sa, r11, -(ca * r12)), _fma(sa, r21, -(ca * r22))
    Dx, Dy, Dz = _fma(sb, gx, -(cb * r00)), _fma(sb, gy, -(cb * r10)), _fma(sb, gz, -(cb * r20))
    l0, l2 = p(R_LP), p(R_LP + 2)
    ax = p(R_L) - _fma(cb, l0, sb * l2)
    m1 = p(R_L + 1) + p(R_LP + 1)
    m2 = p(R_L + 2) + _fma(sb, l0, -(cb * l2))
    rx = p(R_OFF) + _fma(ax, r00, _fma(m2, gx, m1 * hx))
    ry = p(R_OFF + 1) + _fma(ax, r10, _fma(m2, gy, m1 * hy))
    rz = p(R_OFF + 2) + _fma(ax, r20, _fma(m2, gz, m1 * hz))
    return r00, r10, r20, gx, gy, gz, hx, hy, hz, Dx, Dy, Dz, rx, ry, rz


@nb.njit(forceinline=True, **_LEAF)
def _rotor(i, b, C, N, Z, P, U, K, FR, FW, WR, gyro_on, react_on, lean, Z0, o):
    """One rotor's servo, motor and wrench terms of ``derivative``; ``lean`` (a constant): every
    servo first order and every motor a DC motor with quasi-static current, the terms of the
    other models left out.  The servo angles' sines and cosines by angle addition
    (``_sincos_small``, a third of the instructions of the full ones) from those of ``Z0``'s in
    ``FR`` from ``o`` (``_trig``), whose angles are within ``SMALL_TURN`` of ``Z``'s (``Z0 = Z``
    adds sin 0 = 0 and cos 0 = 1: the kept values exactly)."""
    # loads from views at the rotor's slot, stores at ``i0`` plus a constant plus ``b`` through
    # ``_st``: every address affine, without Numba's wraparound of negative indices, so that both
    # the loop across a chunk's vehicles and one vehicle's loop across rotors vectorise
    Zi, Z0i, Ui, Pi = _at(Z, i * C), _at(Z0, i * C), _at(U, i * C), _at(P, i * C)
    FRi, FRo, i0 = _at(FR, i * C), _at(FR, o + i * C), i * C
    def p(f):
        return Pi[(NV + f * N) * C + b]
    # servos, alpha then beta; dd_a, dd_b: joint accelerations for the reaction torque; rt_a,
    # rt_b: joint rates for the gyroscopic tilt-rate part
    dd_a = 0.0
    dd_b = 0.0
    rt_a = 0.0
    rt_b = 0.0
    for s in range(2):
        base = R_SA if s == 0 else R_SB
        th = Zi[(13 + 2 * s * N) * C + b]
        td = Zi[(13 + (2 * s + 1) * N) * C + b]
        kind = p(base)
        r = p(base + 4)
        c = _clip(Ui[(s * N) * C + b], p(base + 5), p(base + 6))
        d1 = _clip(p(base + 1) * (c - th), -r, r)
        wn = p(base + 2)
        acc = 0.0
        d2 = 0.0
        if not lean:
            acc = wn ** 2 * (c - th) - 2.0 * p(base + 3) * wn * td
            if (td >= r and acc > 0) or (td <= -r and acc < 0):
                acc = 0.0
            d2 = _clip(td, -r, r)
        if lean:
            dth = d1
            acc = 0.0
        else:
            dth = d1 if kind == 1.0 else (d2 if kind == 2.0 else 0.0)
        _st(K, i0 + (13 + 2 * s * N) * C + b, dth)
        _st(K, i0 + (13 + (2 * s + 1) * N) * C + b, acc if kind == 2.0 else 0.0)
        if react_on:
            # servo_acceleration: first order -w_c v while the rate is not saturated
            v1 = p(base + 1) * (c - th)
            a1 = -p(base + 1) * v1 if abs(v1) < r else 0.0
            dd = a1 if kind == 1.0 else (acc if kind == 2.0 else 0.0)
            if s == 0:
                dd_a = dd
            else:
                dd_b = dd
        if s == 0:
            rt_a = dth
        else:
            rt_b = dth
    # motor
    w = Zi[(13 + 4 * N) * C + b]
    cur = Zi[(13 + 5 * N) * C + b]
    volt = Ui[(3 * N) * C + b]
    mk = p(M_KIND)
    load = p(R_B) * w * abs(w)
    fric = FRi[b] + p(M_CV) * w
    dyn = p(M_DYN) > 0.5
    if lean:
        dw = (p(M_KT) * ((volt - p(M_KE) * w) * p(M_INVR)) - fric - load) * p(M_INVJ)
        di = 0.0
    else:
        ic = cur if dyn else (volt - p(M_KE) * w) * p(M_INVR)
        dw_dc = (p(M_KT) * ic - fric - load) * p(M_INVJ)
        di = (volt - p(M_R) * cur - p(M_KE) * w) * p(M_INVL)
        wc = _clip(Ui[(2 * N) * C + b], p(M_WMIN), p(M_WMAX))
        itau = p(M_INVTUP) if abs(wc) > abs(w) else p(M_INVTDN)
        dw = dw_dc if mk == 1.0 else ((wc - w) * itau if mk == 2.0 else 0.0)
        di = di if (mk == 1.0 and dyn) else 0.0
    _st(K, i0 + (13 + 4 * N) * C + b, dw)
    _st(K, i0 + (13 + 5 * N) * C + b, di)
    # rotor wrench (Eqs. 7-17) at the servo angles and motor speed
    a = Zi[(13) * C + b]
    be = Zi[(13 + 2 * N) * C + b]
    sda, cda = _sincos_small(a - Z0i[(13) * C + b])
    sdb, cdb = _sincos_small(be - Z0i[(13 + 2 * N) * C + b])
    sa0, ca0 = FRo[b], FRo[(N) * C + b]
    sb0, cb0 = FRo[(2 * N) * C + b], FRo[(3 * N) * C + b]
    sa, ca = _fma(sa0, cda, ca0 * sda), _fma(ca0, cda, -(sa0 * sda))
    sb, cb = _fma(sb0, cdb, cb0 * sdb), _fma(cb0, cdb, -(sb0 * sdb))
    r00, r10, r20, gx, gy, gz, hx, hy, hz, Dx, Dy, Dz, rx, ry, rz = _geometry(Pi, b, N, C, sa, ca, sb, cb)
    # kept for the aerodynamic moments' plug-in (``aero_add``): a few stores, where a branch for
    # them here would cost every flight the plug-in's arithmetic
    _st(FW, i0 + (6 * N) * C + b, Dx)
    _st(FW, i0 + (7 * N) * C + b, Dy)
    _st(FW, i0 + (8 * N) * C + b, Dz)
    _st(FW, i0 + (9 * N) * C + b, rx)
    _st(FW, i0 + (10 * N) * C + b, ry)
    _st(FW, i0 + (11 * N) * C + b, rz)
    ww = w * abs(w)
    T = p(R_K) * ww
    Fx, Fy, Fz = Dx * T, Dy * T, Dz * T
    Q = p(R_SPIN) * (p(R_B) * ww + p(R_IP) * dw)
    Mx = _fma(Dx, Q, _fma(ry, Fz, -(rz * Fy)))
    My = _fma(Dy, Q, _fma(rz, Fx, -(rx * Fz)))
    Mz = _fma(Dz, Q, _fma(rx, Fy, -(ry * Fx)))
    if gyro_on:
        h = p(R_SPIN) * p(R_IP) * w
        wx, wy, wz = Z[10 * C + b], Z[11 * C + b], Z[12 * C + b]
        Mx += h * (wy * Dz - wz * Dy)
        My += h * (wz * Dx - wx * Dz)
        Mz += h * (wx * Dy - wy * Dx)
        # the tilt-rate part h dD/dt: dg/dt = -alpha_dot h_, so dD/dt = beta_dot (cb g + sb e0) - alpha_dot sb h_
        ua, ub = rt_a * sb, rt_b
        Mx += h * (ub * (cb * gx + sb * r00) - ua * hx)
        My += h * (ub * (cb * gy + sb * r10) - ua * hy)
        Mz += h * (ub * (cb * gz + sb * r20) - ua * hz)
    if react_on:
        # -I_a dd_a R_BA e_x - I_b dd_b R_BA (0, sin alpha, -cos alpha)
        ta = p(R_IA) * dd_a
        tb = p(R_IB) * dd_b
        Mx -= ta * r00 + tb * hx
        My -= ta * r10 + tb * hy
        Mz -= ta * r20 + tb * hz
        # the driven parts' momentum H = I_a rt_a e0 + I_b rt_b h_, its beta axis turned by alpha
        # (dh_/dt = rt_a g) and all of it by the body: -I_b rt_a rt_b g - omega x H
        tc = p(R_IB) * (rt_a * rt_b)
        ha, hb = p(R_IA) * rt_a, p(R_IB) * rt_b
        Hx, Hy, Hz = ha * r00 + hb * hx, ha * r10 + hb * hy, ha * r20 + hb * hz
        ox, oy, oz = Z[10 * C + b], Z[11 * C + b], Z[12 * C + b]
        Mx -= tc * gx + (oy * Hz - oz * Hy)
        My -= tc * gy + (oz * Hx - ox * Hz)
        Mz -= tc * gz + (ox * Hy - oy * Hx)
    if C == 1:
        # stored per rotor and summed after the loop: a sum across rotors here is a reduction
        # that keeps the one-vehicle loop (across rotors) from vectorising
        _st(FW, i0 + b, Fx)
        _st(FW, i0 + (N) * C + b, Fy)
        _st(FW, i0 + (2 * N) * C + b, Fz)
        _st(FW, i0 + (3 * N) * C + b, Mx)
        _st(FW, i0 + (4 * N) * C + b, My)
        _st(FW, i0 + (5 * N) * C + b, Mz)
    else:
        # summed here, rotor after rotor across the chunk (the same order): summed after the
        # loop, the rotors' terms get gathered (32 gathers a stage)
        WR[b] += Fx
        WR[C + b] += Fy
        WR[2 * C + b] += Fz
        WR[3 * C + b] += Mx
        WR[4 * C + b] += My
        WR[5 * C + b] += Mz


@nb.njit(**_LEAF)
def aero_add(tag, Z, P, U, WR, FW):
    """The aerodynamic moments' terms of ``derivative`` (``MODE_AERO``; a plug-in, ``TAB[2]``),
    added to the wrench ``WR`` after the rotors': each rotor's drag ``-lambda_1 |w| v_perp`` at its
    hub and rolling moment ``-mu_1 |w| v_perp``, ``v_perp`` the part of the hub's airspeed
    ``v_B + omega x r - R^T wind_W`` in the rotor's plane (``plant.aero.rotor_drag_wrench``), then
    the hull drag's share of its centre of pressure ``r_cp``: the drag of ``omega x r_cp`` and the
    moment ``r_cp x F`` of the whole hull drag (``derivative`` adds the drag of ``v_B - R^T wind_W``).
    The rotors' thrust directions and hub positions are those ``_rotor`` left in ``FW``."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    va = 12 * N * C
    for b in range(C):
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = _rot(Z[3 * C + b], Z[4 * C + b], Z[5 * C + b], Z[6 * C + b])
        ux, uy, uz = U[(4 * N) * C + b], U[(4 * N + 1) * C + b], U[(4 * N + 2) * C + b]
        FW[va + b] = Z[7 * C + b] - (R00 * ux + R10 * uy + R20 * uz)
        FW[va + C + b] = Z[8 * C + b] - (R01 * ux + R11 * uy + R21 * uz)
        FW[va + 2 * C + b] = Z[9 * C + b] - (R02 * ux + R12 * uy + R22 * uz)
    for i in range(NA):
        for b in range(C):
            j = i * C + b
            Dx, Dy, Dz = FW[(6 * N) * C + j], FW[(7 * N) * C + j], FW[(8 * N) * C + j]
            rx, ry, rz = FW[(9 * N) * C + j], FW[(10 * N) * C + j], FW[(11 * N) * C + j]
            w = Z[(13 + 4 * N) * C + j]
            ox, oy, oz = Z[10 * C + b], Z[11 * C + b], Z[12 * C + b]
            vx = FW[va + b] + (oy * rz - oz * ry)
            vy = FW[va + C + b] + (oz * rx - ox * rz)
            vz = FW[va + 2 * C + b] + (ox * ry - oy * rx)
            vn = vx * Dx + vy * Dy + vz * Dz
            px, py, pz = vx - vn * Dx, vy - vn * Dy, vz - vn * Dz
            cd = -P[V_RDRAG * C + b] * abs(w)
            cr = -P[V_RROLL * C + b] * abs(w)
            dFx, dFy, dFz = cd * px, cd * py, cd * pz
            WR[b] += dFx
            WR[C + b] += dFy
            WR[2 * C + b] += dFz
            WR[3 * C + b] += (ry * dFz - rz * dFy) + cr * px
            WR[4 * C + b] += (rz * dFx - rx * dFz) + cr * py
            WR[5 * C + b] += (rx * dFy - ry * dFx) + cr * pz
    for b in range(C):
        wx, wy, wz = Z[10 * C + b], Z[11 * C + b], Z[12 * C + b]
        cx, cy, cz = P[V_CP * C + b], P[(V_CP + 1) * C + b], P[(V_CP + 2) * C + b]
        ex, ey, ez = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx
        d0, d1, d2 = -P[V_PDRAG * C + b], -P[(V_PDRAG + 1) * C + b], -P[(V_PDRAG + 2) * C + b]
        fx = d0 * (FW[va + b] + ex)
        fy = d1 * (FW[va + C + b] + ey)
        fz = d2 * (FW[va + 2 * C + b] + ez)
        WR[b] += d0 * ex
        WR[C + b] += d1 * ey
        WR[2 * C + b] += d2 * ez
        WR[3 * C + b] += cy * fz - cz * fy
        WR[4 * C + b] += cz * fx - cx * fz
        WR[5 * C + b] += cx * fy - cy * fx


@nb.njit(forceinline=True, **_OPT)
def _cr(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@nb.njit(forceinline=True, **_OPT)
def _ax(a, s, b):
    """``a + s b`` of 3-tuples."""
    return (a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2])


@nb.njit(forceinline=True, **_OPT)
def _joint_motion(kind, c, th, td, w_c, wn, zeta, r, lean):
    """A joint's rate and acceleration at angle ``th``, rate state ``td`` and the held command
    ``c`` (clipped to its travel): ``servo_derivative``'s rate and ``servo_acceleration``."""
    v1 = w_c * (c - th)
    if lean:
        return _clip(v1, -r, r), (-w_c * v1 if abs(v1) < r else 0.0)
    acc = wn ** 2 * (c - th) - 2.0 * zeta * wn * td
    if (td >= r and acc > 0) or (td <= -r and acc < 0):
        acc = 0.0
    rate = _clip(v1, -r, r) if kind == 1.0 else (_clip(td, -r, r) if kind == 2.0 else 0.0)
    return rate, ((-w_c * v1 if abs(v1) < r else 0.0) if kind == 1.0 else (acc if kind == 2.0 else 0.0))


MM_SUMS = 15       # moving_mass's sums per vehicle: S (3), J_O's parts (6), Q_F's (3), Q_M's (3)


@nb.njit(forceinline=True, cache=True)
def mm_fields(N, C):
    """Fields of ``moving_mass``'s scratch: the body rate (3 C), then its sums (``MM_SUMS``: per
    rotor for one vehicle, summed after the loop, per vehicle for a chunk)."""
    return 3 * C + MM_SUMS * (N if C == 1 else C)


@nb.njit(forceinline=True, **_OPT)
def _a2p(v0, v1, v2, sb, cb):
    """The alpha link's frame ``[e0, h, g]`` to the propeller's ``[D, h, E]`` (``D = sb g - cb e0``,
    ``E = -sb e0 - cb g``): a vector's coordinates."""
    return -cb * v0 + sb * v2, v1, -sb * v0 - cb * v2


@nb.njit(forceinline=True, **_OPT)
def _p2a(v0, v1, v2, sb, cb):
    """The inverse of ``_a2p``."""
    return -cb * v0 - sb * v2, v1, sb * v0 - cb * v2


@nb.njit(forceinline=True, **_OPT)
def _mm_rotor(i, b, C, N, Z, P, U, X, lean, w1):
    """Rotor ``i``'s two parts of ``moving_mass``'s sums for vehicle ``b`` (``model.mass``): the
    joints' rates and accelerations of the servo model at ``Z``'s state and the held commands.
    The parts' motion in their links' frames, the alpha link's ``A = [e0, h, g]`` and the
    propeller's ``[D, h, E]`` (right-handed; their joint axes and rates are coordinates there),
    the sums turned into B once.  ``w1``: one vehicle's body rate, read before the loop."""
    Zi, Ui, Pi, i0 = _at(Z, i * C), _at(U, i * C), _at(P, i * C), i * C  # the rotor's slot (``_rotor``)
    def p(f):
        return Pi[(NV + f * N) * C + b]
    w = w1 if C == 1 else (X[b], X[C + b], X[2 * C + b])
    ang_a, ang_b = Zi[(13) * C + b], Zi[(13 + 2 * N) * C + b]
    rt_a, dd_a = _joint_motion(p(R_SA), _clip(Ui[b], p(R_SA + 5), p(R_SA + 6)), ang_a, Zi[(13 + N) * C + b],
                               p(R_SA + 1), p(R_SA + 2), p(R_SA + 3), p(R_SA + 4), lean)
    rt_b, dd_b = _joint_motion(p(R_SB), _clip(Ui[(N) * C + b], p(R_SB + 5), p(R_SB + 6)), ang_b,
                               Zi[(13 + 3 * N) * C + b], p(R_SB + 1), p(R_SB + 2), p(R_SB + 3), p(R_SB + 4), lean)
    sa, ca = sincos(ang_a)
    sb, cb = sincos(ang_b)
    e0 = (p(R_RBA), p(R_RBA + 3), p(R_RBA + 6))
    e1 = (p(R_RBA + 1), p(R_RBA + 4), p(R_RBA + 7))
    e2 = (p(R_RBA + 2), p(R_RBA + 5), p(R_RBA + 8))
    g = (ca * e1[0] + sa * e2[0], ca * e1[1] + sa * e2[1], ca * e1[2] + sa * e2[2])
    h = (sa * e1[0] - ca * e2[0], sa * e1[1] - ca * e2[1], sa * e1[2] - ca * e2[2])
    D = (sb * g[0] - cb * e0[0], sb * g[1] - cb * e0[1], sb * g[2] - cb * e0[2])
    E = (-sb * e0[0] - cb * g[0], -sb * e0[1] - cb * g[1], -sb * e0[2] - cb * g[2])
    def dots(v):     # coordinates in A
        return (v[0] * e0[0] + v[1] * e0[1] + v[2] * e0[2], v[0] * h[0] + v[1] * h[1] + v[2] * h[2],
                v[0] * g[0] + v[1] * g[1] + v[2] * g[2])
    def toB(v):      # from A
        return (v[0] * e0[0] + v[1] * h[0] + v[2] * g[0], v[0] * e0[1] + v[1] * h[1] + v[2] * g[1],
                v[0] * e0[2] + v[1] * h[2] + v[2] * g[2])
    wA = dots(w)
    jA = dots((p(R_OFF), p(R_OFF + 1), p(R_OFF + 2)))
    # alpha's part: rho = rt_a e0, drho = dd_a e0; e0 x (its centre from the joint) and e0 x that
    pa = (p(R_PAC), p(R_PAC + 1), p(R_PAC + 2))
    cA = (jA[0] + pa[0], jA[1] + pa[1], jA[2] + pa[2])
    r2 = rt_a * rt_a
    dcA = (0.0, -rt_a * pa[2], rt_a * pa[1])
    ddcA = (0.0, -dd_a * pa[2] - r2 * pa[1], dd_a * pa[1] - r2 * pa[2])
    relA = _ax(ddcA, 2.0, _cr(wA, dcA))
    ma = p(R_PAM)
    I0, I1, I2 = p(R_PAI), p(R_PAI + 1), p(R_PAI + 2)
    tA = _cr(cA, relA)
    # I psi + w x I rho + rho x I w (rho x I rho = 0)
    qmA = (ma * tA[0] + I0 * dd_a, ma * tA[1] + rt_a * wA[2] * (I0 + I1 - I2), ma * tA[2] - rt_a * wA[1] * (I0 + I2 - I1))
    # beta's part, in the propeller's frame: rho = rt_a e0 + rt_b h, drho = dd_a e0 + dd_b h + rt_a rt_b g
    wP = _a2p(wA[0], wA[1], wA[2], sb, cb)
    r = _a2p(rt_a, rt_b, 0.0, sb, cb)
    q = _a2p(dd_a, dd_b, rt_a * rt_b, sb, cb)
    L0, L1, L2 = p(R_L), p(R_L + 1), p(R_L + 2)
    dP = (p(R_LP) + p(R_PBC), p(R_LP + 1) + p(R_PBC + 1), p(R_LP + 2) + p(R_PBC + 2))
    jbP = _a2p(jA[0] + L0, jA[1] + L1, jA[2] + L2, sb, cb)
    cP = (jbP[0] + dP[0], jbP[1] + dP[1], jbP[2] + dP[2])
    deP = _a2p(0.0, -rt_a * L2, rt_a * L1, sb, cb)
    ddeP = _a2p(0.0, -dd_a * L2 - r2 * L1, dd_a * L1 - r2 * L2, sb, cb)
    dl = _cr(r, dP)
    dcP = _ax(deP, 1.0, dl)
    ddcP = _ax(_ax(ddeP, 1.0, _cr(q, dP)), 1.0, _cr(r, dl))
    relP = _ax(ddcP, 2.0, _cr(wP, dcP))
    mb = p(R_PBM)
    J0, J1, J2 = p(R_PBI), p(R_PBI + 1), p(R_PBI + 2)
    psi = _ax(q, 1.0, _cr(wP, r))
    Ir = (J0 * r[0], J1 * r[1], J2 * r[2])
    a1, a2, a3 = _cr(wP, Ir), _cr(r, (J0 * wP[0], J1 * wP[1], J2 * wP[2])), _cr(r, Ir)
    tP = _cr(cP, relP)
    qmP = (mb * tP[0] + J0 * psi[0] + a1[0] + a2[0] + a3[0], mb * tP[1] + J1 * psi[1] + a1[1] + a2[1] + a3[1],
           mb * tP[2] + J2 * psi[2] + a1[2] + a2[2] + a3[2])
    # both in A, then in B
    qm = _ax(qmA, 1.0, _p2a(qmP[0], qmP[1], qmP[2], sb, cb))
    rb = _p2a(relP[0], relP[1], relP[2], sb, cb)
    QF = toB((ma * relA[0] + mb * rb[0], ma * relA[1] + mb * rb[1], ma * relA[2] + mb * rb[2]))
    QM = toB(qm)
    c1 = toB(cA)
    c2 = toB(_p2a(cP[0], cP[1], cP[2], sb, cb))
    S = (ma * c1[0] + mb * c2[0], ma * c1[1] + mb * c2[1], ma * c1[2] + mb * c2[2])
    # inertia about O: the principal moments along the frames' axes (h shared) and m (|c|^2 E - c c^T)
    Ih = I1 + J1
    k1 = ma * (c1[0] * c1[0] + c1[1] * c1[1] + c1[2] * c1[2])
    k2 = mb * (c2[0] * c2[0] + c2[1] * c2[1] + c2[2] * c2[2])
    def jo(x, y):
        return (I0 * e0[x] * e0[y] + Ih * h[x] * h[y] + I2 * g[x] * g[y] + J0 * D[x] * D[y] + J2 * E[x] * E[y]
                - ma * c1[x] * c1[y] - mb * c2[x] * c2[y])
    kk = k1 + k2
    j00, j11, j22 = jo(0, 0) + kk, jo(1, 1) + kk, jo(2, 2) + kk
    j01, j02, j12 = jo(0, 1), jo(0, 2), jo(1, 2)
    # written out field by field: a tuple indexed in a loop is not a vector's lanes
    if C == 1:
        # stored per rotor and summed after the loop (``_rotor``: a sum here keeps the loop across
        # rotors from vectorising)
        _st(X, 3 + i0 + 0 * N + b, S[0])
        _st(X, 3 + i0 + 1 * N + b, S[1])
        _st(X, 3 + i0 + 2 * N + b, S[2])
        _st(X, 3 + i0 + 3 * N + b, j00)
        _st(X, 3 + i0 + 4 * N + b, j11)
        _st(X, 3 + i0 + 5 * N + b, j22)
        _st(X, 3 + i0 + 6 * N + b, j01)
        _st(X, 3 + i0 + 7 * N + b, j02)
        _st(X, 3 + i0 + 8 * N + b, j12)
        _st(X, 3 + i0 + 9 * N + b, QF[0])
        _st(X, 3 + i0 + 10 * N + b, QF[1])
        _st(X, 3 + i0 + 11 * N + b, QF[2])
        _st(X, 3 + i0 + 12 * N + b, QM[0])
        _st(X, 3 + i0 + 13 * N + b, QM[1])
        _st(X, 3 + i0 + 14 * N + b, QM[2])
    else:
        X[3 * C + b] += S[0]
        X[4 * C + b] += S[1]
        X[5 * C + b] += S[2]
        X[6 * C + b] += j00
        X[7 * C + b] += j11
        X[8 * C + b] += j22
        X[9 * C + b] += j01
        X[10 * C + b] += j02
        X[11 * C + b] += j12
        X[12 * C + b] += QF[0]
        X[13 * C + b] += QF[1]
        X[14 * C + b] += QF[2]
        X[15 * C + b] += QM[0]
        X[16 * C + b] += QM[1]
        X[17 * C + b] += QM[2]


@nb.njit(**_LEAF)
def moving_mass(tag, Z, P, U, K, WR, X, ctl):
    """The moving mass distribution (``MODE_MASS``, twin of ``model.mass``), one of two jobs:

    * the plant (``ctl`` false): the body's accelerations, twin of
      ``model.mass.moving_state_derivative``: ``K``'s velocity and body-rate rows rewritten from the
      wrench ``WR`` (no servo reaction in it), the joints' angles and the rates and accelerations of
      the servo model at ``Z``'s state and the held commands ``U`` (``servo_derivative``,
      ``servo_acceleration``);
    * the controller's feed-forward (``ctl``, twin of ``Controller.moving_parts_wrench``): the
      desired wrench ``WR`` (``control_update``'s, 6 C) of the rigid body made the moving one's
      that gives the same accelerations of O and the body, with the body rate in ``X[0:3C]``
      (the controller's) and the parts' motion as for the plant.

    Vectorised: the loop across a chunk's vehicles innermost (one vehicle's across rotors).
    ``X`` (``mm_fields``) is scratch; a plug-in, so that the default loop's code does not hold it."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    FS = N if C == 1 else C
    if not ctl:
        for f in range(3):
            for b in range(C):
                X[f * C + b] = Z[(10 + f) * C + b]
    lean = True
    for j in range(NA * C):
        lean &= (P[(NV + R_SA * N) * C + j] == 1.0) & (P[(NV + R_SB * N) * C + j] == 1.0)
    if C > 1:
        for j in range(MM_SUMS * C):
            X[3 * C + j] = 0.0
    # one vehicle's body rate read once, before the loop: read from X in it (where the loop
    # stores the rotors' terms), it kept the loop across rotors from vectorising (2.7x slower)
    w1 = (X[0], X[1], X[2])
    if lean:
        for i in range(NA):
            for b in range(C):
                _mm_rotor(i, b, C, N, Z, P, U, X, True, w1)
    else:
        for i in range(NA):
            for b in range(C):
                _mm_rotor(i, b, C, N, Z, P, U, X, False, w1)
    if C == 1:
        for f in range(MM_SUMS):
            s = 0.0
            for i in range(NA):
                s += X[3 + f * N + i]
            X[3 + f * N] = s
    for b in range(C):
        def q(f):
            return X[3 * C + f * FS + b]
        w = (X[b], X[C + b], X[2 * C + b])
        S = (P[V_S0 * C + b] + q(0), P[(V_S0 + 1) * C + b] + q(1), P[(V_S0 + 2) * C + b] + q(2))
        # J_O = J - (the parts' at rest) + (the parts' now)
        d00, d11, d22 = q(3) - P[V_JPR * C + b], q(4) - P[(V_JPR + 1) * C + b], q(5) - P[(V_JPR + 2) * C + b]
        d01, d02, d12 = q(6) - P[(V_JPR + 3) * C + b], q(7) - P[(V_JPR + 4) * C + b], q(8) - P[(V_JPR + 5) * C + b]
        j00, j11, j22 = P[V_J * C + b] + d00, P[(V_J + 4) * C + b] + d11, P[(V_J + 8) * C + b] + d22
        j01, j02, j12 = P[(V_J + 1) * C + b] + d01, P[(V_J + 2) * C + b] + d02, P[(V_J + 5) * C + b] + d12
        wwS = _cr(w, _cr(w, S))
        QF = (q(9) + wwS[0], q(10) + wwS[1], q(11) + wwS[2])
        QM = (q(12), q(13), q(14))
        im = P[V_INVM * C + b]
        Jw = (j00 * w[0] + j01 * w[1] + j02 * w[2], j01 * w[0] + j11 * w[1] + j12 * w[2],
              j02 * w[0] + j12 * w[1] + j22 * w[2])
        t1 = _cr(w, Jw)
        # J_c = J_O - (|S|^2 E - S S^T) / M
        ss = S[0] * S[0] + S[1] * S[1] + S[2] * S[2]
        a00, a11, a22 = j00 - (ss - S[0] * S[0]) * im, j11 - (ss - S[1] * S[1]) * im, j22 - (ss - S[2] * S[2]) * im
        a01, a02, a12 = j01 + S[0] * S[1] * im, j02 + S[0] * S[2] * im, j12 + S[1] * S[2] * im
        if ctl and P[V_PFF * C + b] > 0.5:
            # the rigid body's accelerations of the desired wrench: a_O - g = F / M, J domega = M_B - w x J w
            J = V_J * C + b
            Ji = V_JINV * C + b
            Jw0 = (P[J] * w[0] + P[J + C] * w[1] + P[J + 2 * C] * w[2],
                   P[J + 3 * C] * w[0] + P[J + 4 * C] * w[1] + P[J + 5 * C] * w[2],
                   P[J + 6 * C] * w[0] + P[J + 7 * C] * w[1] + P[J + 8 * C] * w[2])
            t0 = _cr(w, Jw0)
            e = (WR[3 * C + b] - t0[0], WR[4 * C + b] - t0[1], WR[5 * C + b] - t0[2])
            dw = (P[Ji] * e[0] + P[Ji + C] * e[1] + P[Ji + 2 * C] * e[2],
                  P[Ji + 3 * C] * e[0] + P[Ji + 4 * C] * e[1] + P[Ji + 5 * C] * e[2],
                  P[Ji + 6 * C] * e[0] + P[Ji + 7 * C] * e[1] + P[Ji + 8 * C] * e[2])
            # F - Q_F = F_rigid + domega x S; M_O = J_c domega + w x J_O w + Q_M + S x (F - Q_F) / M
            wS = _cr(dw, S)
            Fr = (WR[b] + wS[0], WR[C + b] + wS[1], WR[2 * C + b] + wS[2])
            sF = _cr(S, Fr)
            WR[b] = Fr[0] + QF[0]
            WR[C + b] = Fr[1] + QF[1]
            WR[2 * C + b] = Fr[2] + QF[2]
            WR[3 * C + b] = (a00 * dw[0] + a01 * dw[1] + a02 * dw[2]) + t1[0] + QM[0] + sF[0] * im
            WR[4 * C + b] = (a01 * dw[0] + a11 * dw[1] + a12 * dw[2]) + t1[1] + QM[1] + sF[1] * im
            WR[5 * C + b] = (a02 * dw[0] + a12 * dw[1] + a22 * dw[2]) + t1[2] + QM[2] + sF[2] * im
        if ctl:
            continue
        Fr = (WR[b] - QF[0], WR[C + b] - QF[1], WR[2 * C + b] - QF[2])
        t2 = _cr(S, Fr)
        r0 = WR[3 * C + b] - t1[0] - QM[0] - t2[0] * im
        r1 = WR[4 * C + b] - t1[1] - QM[1] - t2[1] * im
        r2 = WR[5 * C + b] - t1[2] - QM[2] - t2[2] * im
        # solved by J_c's adjugate
        c00, c01, c02 = a11 * a22 - a12 * a12, a02 * a12 - a01 * a22, a01 * a12 - a02 * a11
        c11, c12, c22 = a00 * a22 - a02 * a02, a01 * a02 - a00 * a12, a00 * a11 - a01 * a01
        idet = 1.0 / (a00 * c00 + a01 * c01 + a02 * c02)
        dw = ((c00 * r0 + c01 * r1 + c02 * r2) * idet, (c01 * r0 + c11 * r1 + c12 * r2) * idet,
              (c02 * r0 + c12 * r1 + c22 * r2) * idet)
        wS = _cr(dw, S)
        qx, qy, qz, qw = Z[3 * C + b], Z[4 * C + b], Z[5 * C + b], Z[6 * C + b]
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = _rot(qx, qy, qz, qw)
        gr = P[V_G * C + b]
        v = (Z[7 * C + b], Z[8 * C + b], Z[9 * C + b])
        wv = _cr(w, v)
        K[7 * C + b] = -gr * R20 + (Fr[0] - wS[0]) * im - wv[0]
        K[8 * C + b] = -gr * R21 + (Fr[1] - wS[1]) * im - wv[1]
        K[9 * C + b] = -gr * R22 + (Fr[2] - wS[2]) * im - wv[2]
        K[10 * C + b] = dw[0]
        K[11 * C + b] = dw[1]
        K[12 * C + b] = dw[2]


@nb.njit(**_LEAF)
def derivative(tag, Z, P, U, K, WR, FR, FW, mode, TAB):
    """``K = dZ/dt`` and ``WR`` = total (rotors + aero + servo reaction) ``F_B`` (N), ``M_B``
    (N m): twin of the reference loop's ``f`` (servo_derivative, speed_derivative /
    motor_derivative / speed_lag_derivative, rotor_wrench with omega_dot, aero_wrench (linear
    or the vehicle's table in ``TAB``), with ``react_on`` servo_reaction_torque of
    servo_acceleration, state_derivative); ``mode`` from ``chunk_mode``.  ``FR``
    (``fr_fields``) and ``FW`` (``fw_fields``) are scratch (separate arrays: views of one keep the
    loops from vectorising): the motors' Coulomb friction, the tables' scratch and the servo
    angles' sines and cosines, kept for ``rk4_step``; each rotor's wrench (one vehicle; a chunk
    sums the rotors' wrenches into ``WR`` in the rotor loop), thrust direction and hub position."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    _trig(C, N, NA, Z, FR, _fr_kept(N, C))
    _derivative(tag, Z, P, U, K, WR, FR, FW, mode, TAB, Z, _fr_kept(N, C))


@nb.njit(forceinline=True, **_LEAF)
def _derivative(tag, Z, P, U, K, WR, FR, FW, mode, TAB, Z0, o):
    """``derivative`` with ``_rotor``'s ``Z0`` and ``o``; inlined in ``rk4_step`` (a call
    costs a one-vehicle step the pushing of 70 arguments)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    gyro_on = (mode & MODE_GYRO) != 0
    react_on = (mode & MODE_REACT) != 0
    # Coulomb friction (tanh) in its own loop, only when a motor has it: a call in the rotor
    # loop would keep that loop from vectorising (FR must not be a view of WR, or it does not either)
    for j in range(NA * C):
        FR[j] = 0.0
    if mode & MODE_COULOMB:
        for i in range(NA):
            Zi, Pi = _at(Z, i * C), _at(P, i * C)  # views at the rotor's slot (``_rotor``)
            for b in range(C):
                tc = Pi[(NV + M_TC * N) * C + b]
                if tc != 0.0:
                    _st(FR, i * C + b, tc * math.tanh(Zi[(13 + 4 * N) * C + b] / Pi[(NV + M_WS * N) * C + b]))
    if C > 1:
        for j in range(NWR * C):
            WR[j] = 0.0
    if mode & MODE_LEAN:
        for i in range(NA):
            for b in range(C):
                _rotor(i, b, C, N, Z, P, U, K, FR, FW, WR, gyro_on, react_on, True, Z0, o)
    else:
        for i in range(NA):
            for b in range(C):
                _rotor(i, b, C, N, Z, P, U, K, FR, FW, WR, gyro_on, react_on, False, Z0, o)
    if C == 1:
        for f in range(NWR):
            s = 0.0
            for i in range(NA):
                s += FW[f * N + i]
            WR[f] = s
    # the aerodynamic moments and tables, each a plug-in (the loops above and below vectorise,
    # and in them a branch for either cost every flight a quarter of a chunk's step)
    if mode & MODE_AERO:
        _plug(int(TAB[2]), NA, Z, P, U, WR, FW, WR)                 # aero_add
    if mode & MODE_TABLES:
        _plug(int(TAB[0]), NA, Z, P, U, TAB, WR, FR[N * C:])        # tables_add
    for b in range(C):
        qx, qy, qz, qw = Z[3 * C + b], Z[4 * C + b], Z[5 * C + b], Z[6 * C + b]
        vx, vy, vz = Z[7 * C + b], Z[8 * C + b], Z[9 * C + b]
        wx, wy, wz = Z[10 * C + b], Z[11 * C + b], Z[12 * C + b]
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = _rot(qx, qy, qz, qw)
        # the plant's linear drag of the airspeed v_B - R^T wind_W (at a centre of pressure off the
        # centre of mass, ``aero_add`` adds the rest)
        ux, uy, uz = U[(4 * N) * C + b], U[(4 * N + 1) * C + b], U[(4 * N + 2) * C + b]
        WR[b] += -P[V_PDRAG * C + b] * (vx - (R00 * ux + R10 * uy + R20 * uz))
        WR[C + b] += -P[(V_PDRAG + 1) * C + b] * (vy - (R01 * ux + R11 * uy + R21 * uz))
        WR[2 * C + b] += -P[(V_PDRAG + 2) * C + b] * (vz - (R02 * ux + R12 * uy + R22 * uz))
        K[b] = _fma(R00, vx, _fma(R01, vy, R02 * vz))
        K[C + b] = _fma(R10, vx, _fma(R11, vy, R12 * vz))
        K[2 * C + b] = _fma(R20, vx, _fma(R21, vy, R22 * vz))
        K[3 * C + b] = 0.5 * _fma(qw, wx, _fma(qy, wz, -(qz * wy)))
        K[4 * C + b] = 0.5 * _fma(qw, wy, _fma(qz, wx, -(qx * wz)))
        K[5 * C + b] = 0.5 * _fma(qw, wz, _fma(qx, wy, -(qy * wx)))
        K[6 * C + b] = -0.5 * _fma(qx, wx, _fma(qy, wy, qz * wz))
        g = P[V_G * C + b]
        im = P[V_INVM * C + b]
        K[7 * C + b] = _fma(-g, R20, WR[b] * im) - _fma(wy, vz, -(wz * vy))
        K[8 * C + b] = _fma(-g, R21, WR[C + b] * im) - _fma(wz, vx, -(wx * vz))
        K[9 * C + b] = _fma(-g, R22, WR[2 * C + b] * im) - _fma(wx, vy, -(wy * vx))
        J = V_J * C + b
        Jwx = _fma(P[J], wx, _fma(P[J + C], wy, P[J + 2 * C] * wz))
        Jwy = _fma(P[J + 3 * C], wx, _fma(P[J + 4 * C], wy, P[J + 5 * C] * wz))
        Jwz = _fma(P[J + 6 * C], wx, _fma(P[J + 7 * C], wy, P[J + 8 * C] * wz))
        ex = WR[3 * C + b] - _fma(wy, Jwz, -(wz * Jwy))
        ey = WR[4 * C + b] - _fma(wz, Jwx, -(wx * Jwz))
        ez = WR[5 * C + b] - _fma(wx, Jwy, -(wy * Jwx))
        Ji = V_JINV * C + b
        K[10 * C + b] = _fma(P[Ji], ex, _fma(P[Ji + C], ey, P[Ji + 2 * C] * ez))
        K[11 * C + b] = _fma(P[Ji + 3 * C], ex, _fma(P[Ji + 4 * C], ey, P[Ji + 5 * C] * ez))
        K[12 * C + b] = _fma(P[Ji + 6 * C], ex, _fma(P[Ji + 7 * C], ey, P[Ji + 8 * C] * ez))
    if mode & MODE_MASS:
        _plug(int(TAB[1]), NA, Z, P, U, K, WR, FW)                  # moving_mass (the plant's)


@nb.njit(**_LEAF)
def project(tag, Z, P, U):
    """After a step: normalise ``q_WB``; ``servo_project``; ``motor_project``."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    for b in range(C):
        qx, qy, qz, qw = Z[3 * C + b], Z[4 * C + b], Z[5 * C + b], Z[6 * C + b]
        iq = 1.0 / math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        Z[3 * C + b] = qx * iq
        Z[4 * C + b] = qy * iq
        Z[5 * C + b] = qz * iq
        Z[6 * C + b] = qw * iq
    for i in range(NA):
        Zi, Pi, Ui, i0 = _at(Z, i * C), _at(P, i * C), _at(U, i * C), i * C  # the rotor's slot (``_rotor``)
        for b in range(C):
            def p(f):
                return Pi[(NV + f * N) * C + b]
            for s in range(2):
                base = R_SA if s == 0 else R_SB
                kind = p(base)
                lo, hi, r = p(base + 5), p(base + 6), p(base + 4)
                c = _clip(Ui[(s * N) * C + b], lo, hi)
                th = _clip(Zi[(13 + 2 * s * N) * C + b], lo, hi)
                if kind == 0.0:
                    th = c
                td2 = _clip(Zi[(13 + (2 * s + 1) * N) * C + b], -r, r)
                if (th >= hi and td2 > 0) or (th <= lo and td2 < 0):
                    td2 = 0.0
                td1 = _clip(p(base + 1) * (c - th), -r, r)
                _st(Z, i0 + (13 + 2 * s * N) * C + b, th)
                _st(Z, i0 + (13 + (2 * s + 1) * N) * C + b, td1 if kind == 1.0 else (td2 if kind == 2.0 else 0.0))
            mk = p(M_KIND)
            w = Zi[(13 + 4 * N) * C + b]
            if mk == 0.0:
                w = _clip(Ui[(2 * N) * C + b], p(M_WMIN), p(M_WMAX))
            volt = Ui[(3 * N) * C + b]
            iq = (volt - p(M_KE) * w) / p(M_R)
            cur = Zi[(13 + 5 * N) * C + b]
            _st(Z, i0 + (13 + 4 * N) * C + b, w)
            _st(Z, i0 + (13 + 5 * N) * C + b, (cur if p(M_DYN) > 0.5 else iq) if mk == 1.0 else 0.0)


@nb.njit(**_LEAF)
def rk4_step(tag, Z, P, U, dt, ZS, ZB, K1, K2, K3, K4, WR, FR, FW, mode, TAB):
    """RK4 of ``derivative`` with ``U`` held, ``K1`` given (already evaluated at ``Z``, with the
    servo angles' sines and cosines kept in ``FR``), then ``project``.  A stage takes a servo
    angle's sine and cosine by angle addition from the step's when the angle is within
    ``SMALL_TURN`` of ``Z``'s, else in full: decided angle by angle, so that a vehicle's result
    does not depend on the other vehicles of its chunk (``MODE_NEAR``: no angle can be far).
    ``ZB`` (as ``Z``) is scratch: the angles the additions start from, at a stage with a far angle."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    n = (13 + 6 * N) * C
    h = dt / 2
    ok = _fr_kept(N, C)
    os_ = _fr_stage(N, C)
    for st in range(3):
        Kp = K1 if st == 0 else (K2 if st == 1 else K3)
        Kn = K2 if st == 0 else (K3 if st == 1 else K4)
        c = h if st < 2 else dt
        for j in range(n):
            ZS[j] = _fma(c, Kp[j], Z[j])
        far = 0     # a count (a max would not vectorise); NaN counts as near and stays NaN
        if not mode & MODE_NEAR:
            for j in range(13 * C, (13 + N) * C):
                far += 1 if abs(ZS[j] - Z[j]) > SMALL_TURN else 0
            for j in range((13 + 2 * N) * C, (13 + 3 * N) * C):
                far += 1 if abs(ZS[j] - Z[j]) > SMALL_TURN else 0
        if far == 0:
            _derivative(tag, ZS, P, U, Kn, WR, FR, FW, mode, TAB, Z, ok)
            continue
        # the far angles in full at the stage (the addition from their own angles adds sin 0 = 0
        # and cos 0 = 1 exactly), the near ones from the step's, as with no far angle at all
        for s in range(2):
            for i in range(NA):
                for b in range(C):
                    j = (13 + 2 * s * N + i) * C + b
                    fs = os_ + (2 * s * N + i) * C + b
                    fk = ok + (2 * s * N + i) * C + b
                    if abs(ZS[j] - Z[j]) > SMALL_TURN:
                        ZB[j] = ZS[j]
                        FR[fs], FR[fs + N * C] = sincos(ZS[j])
                    else:
                        ZB[j] = Z[j]
                        FR[fs], FR[fs + N * C] = FR[fk], FR[fk + N * C]
        _derivative(tag, ZS, P, U, Kn, WR, FR, FW, mode, TAB, ZB, os_)
    s = dt / 6
    for j in range(n):
        Z[j] = _fma(s, K1[j] + 2.0 * (K2[j] + K3[j]) + K4[j], Z[j])
    project(tag, Z, P, U)


# ---- allocation: twins of control.allocation.recover_rotor and the allocators ----------
@nb.njit(forceinline=True, **_OPT)
def _wrap_near(x, ref, lo, hi):
    """Twin of ``allocation._wrap_near`` (closed form, branch-free): ``(y, violation)``."""
    k0 = np.rint((ref - x) * INV_TWO_PI)
    k_lo = np.ceil((lo - ANGLE_TOL - x) * INV_TWO_PI)      # -inf / +inf for infinite limits
    k_hi = np.floor((hi + ANGLE_TOL - x) * INV_TWO_PI)
    y_up = x + TWO_PI * k_lo
    y_dn = x + TWO_PI * k_hi
    v_up = y_up - hi
    v_dn = lo - y_dn
    dn = (v_dn < v_up) | ((v_dn == v_up) & (abs(y_dn - ref) <= abs(y_up - ref)))
    k = min(max(k0, k_lo), k_hi) if k_lo <= k_hi else (k_hi if dn else k_lo)
    y = x + TWO_PI * k
    viol = max(lo - y, 0.0, y - hi)
    return y, (0.0 if viol <= ANGLE_TOL else viol)


@nb.njit(**_LEAF)
def recover(P, i, N, C, b, fx, fy, fz, alpha0, beta0):
    """Twin of ``allocation.recover_rotor`` for rotor ``i`` of vehicle ``b``: ``(alpha, beta, T)``."""
    def p(f):
        return P[(NV + f * N) * C + i * C + b]
    kind = int(p(R_AK))
    a_tilt, b_tilt = p(R_ATILT) > 0.5, p(R_BTILT) > 0.5
    bidir = p(R_BIDIR) > 0.5
    a0 = alpha0 if a_tilt else p(R_AFIX)
    b0 = beta0 if b_tilt else p(R_BFIX)
    T = math.sqrt(fx * fx + fy * fy + fz * fz)
    if kind == KIND_FIXED:
        return a0, b0, fx * p(R_E) + fy * p(R_E + 1) + fz * p(R_E + 2)
    if T == 0.0:
        return a0, b0, 0.0
    # the candidates as scalars (j-th of the reference's list): no arrays on this per-rotor path
    if kind == KIND_BOTH:
        h = math.hypot(fy, fz)
        if h <= AXIS_TOL * T:
            a = a0
            bb = math.atan2(fy * math.cos(a) + fz * math.sin(a), -fx)
        else:
            a = math.atan2(fz, fy)
            bb = math.atan2(h, -fx)
        nc = 4 if bidir else 2
    elif kind == KIND_ALPHA:
        sb = math.sin(b0)
        a = math.atan2(fz * sb, fy * sb)
        bb = b0
        nc = 2 if bidir else 1
    else:
        a = a0
        bb = math.atan2(fy * p(R_E + 4) + fz * p(R_E + 5), -fx)
        nc = 2 if bidir else 1
    best_k = math.inf
    best_d = math.inf
    ra, rb, rt = a0, b0, 0.0
    for j in range(nc):
        if j == 0:
            ja, jb, t = a, bb, T
        elif kind == KIND_BOTH:
            if j == 1:
                ja, jb, t = a + math.pi, -bb, T
            elif j == 2:
                ja, jb, t = a + math.pi, math.pi - bb, -T
            else:
                ja, jb, t = a, bb - math.pi, -T
        elif kind == KIND_ALPHA:
            ja, jb, t = a + math.pi, b0, -T
        else:
            ja, jb, t = a0, bb - math.pi, -T
        va = 0.0
        vb = 0.0
        if a_tilt:
            ja, va = _wrap_near(ja, a0, p(R_AMIN), p(R_AMAX))
        if b_tilt:
            jb, vb = _wrap_near(jb, b0, p(R_BMIN), p(R_BMAX))
        sv = 1.0 if (t < 0 and not bidir) else 0.0
        key = va + vb + sv
        d = abs(ja - a0) + abs(jb - b0)
        if key < best_k or (key == best_k and d < best_d):
            best_k, best_d = key, d
            ra, rb, rt = ja, jb, t
    return ra, rb, rt


@nb.njit(forceinline=True, **_OPT)
def _recover_both(a0, b0, fx, fy, fz, a_min, a_max, b_min, b_max):
    """``recover`` for a rotor whose two joints tilt and whose motor turns one way (the candidates
    ``(a, b, T)`` and ``(a + pi, -b, T)``), branch-free so that it vectorises: ``(alpha, beta, T)``."""
    T = math.sqrt(fx * fx + fy * fy + fz * fz)
    h = math.sqrt(fy * fy + fz * fz)
    along = h <= AXIS_TOL * T
    sa0, ca0 = sincos(a0)
    a = a0 if along else atan2v(fz, fy)
    bb = atan2v(fy * ca0 + fz * sa0 if along else h, -fx)
    ja1, va1 = _wrap_near(a, a0, a_min, a_max)
    jb1, vb1 = _wrap_near(bb, b0, b_min, b_max)
    ja2, va2 = _wrap_near(a + math.pi, a0, a_min, a_max)
    jb2, vb2 = _wrap_near(-bb, b0, b_min, b_max)
    k1 = va1 + vb1
    k2 = va2 + vb2
    d1 = abs(ja1 - a0) + abs(jb1 - b0)
    d2 = abs(ja2 - a0) + abs(jb2 - b0)
    second = (k2 < k1) | ((k2 == k1) & (d2 < d1))
    ra = ja2 if second else ja1
    rb = jb2 if second else jb1
    zero = T == 0.0
    return (a0 if zero else ra), (b0 if zero else rb), T


# the limits' steps: control.allocation's own functions compiled (each calling the compiled others)
def _twin(fn, **callees):
    g = dict(fn.__globals__)
    g.update(callees)
    return nb.njit(**_LEAF)(type(fn)(fn.__code__, g, fn.__name__, fn.__defaults__, fn.__closure__))


_limit_violation = _twin(_alloc.limit_violation)
_limit_clip = _twin(_alloc.limit_clip)
_limit_axis = _twin(_alloc._limit_axis)
_limit_column = _twin(_alloc._limit_column)
_limit_residual = _twin(_alloc.limit_residual)
_solve6 = _twin(_alloc._solve6)
_limit_solve = _twin(_alloc.limit_solve, _limit_axis=_limit_axis, _limit_column=_limit_column, _solve6=_solve6)
_limit_check = _twin(_alloc.limit_check, limit_violation=_limit_violation, limit_clip=_limit_clip)
_limit_start = _twin(_alloc.limit_start, limit_check=_limit_check)
_coast_wrench = _twin(_alloc.coast_wrench)
_present_fit = _twin(_alloc.present_fit, _limit_column=_limit_column)
_present_axis = _twin(_alloc._present_axis)
_present_solve = _twin(_alloc.present_solve, _present_axis=_present_axis, _limit_column=_limit_column,
                       _solve6=_solve6)


@nb.njit(forceinline=True, cache=True)
def sw_fields(N):
    """Scratch of the limits (``limits``) for ``N`` rotor slots, then of the present-state
    allocation (``_present``: the measured thrusts, ``present_fit``'s)."""
    return N * (NLG + 8) + 54 + N + 6 * N + N * N + 3 * N + 6


@nb.njit(forceinline=True, cache=True)
def cw_fields(N, C):
    """Fields of ``control_update``'s scratch ``CW`` (its comment gives the layout)."""
    return 6 + 5 * N + 6 * C + sw_fields(N)


@nb.njit(**_LEAF)
def limits(P, N, NA, C, b, w6, a_meas, b_meas, ra, rb, out_a, out_b, out_T, SW, resolve_off):
    """Twin of ``_Allocator._limits`` for vehicle ``b``: every rotor kept within its joints' travel
    and thrust cap, clipping and re-solving the rest (``control.allocation``'s limit functions).
    ``SW`` (``sw_fields(N)``): the geometry, then the desired forces ``F`` (3 N, arm frame; the
    caller's), fixed flags, weights, the held angles, the pinned alphas, the residual and the 6 x 6 system;
    ``ra, rb``: the angles ``recover`` keeps near; a rotor whose ``R_WCOL`` is 0 is switched off."""
    G = SW[0:N * NLG]
    F = SW[N * NLG:N * (NLG + 3)]
    fixed = SW[N * (NLG + 3):N * (NLG + 4)]
    wc2 = SW[N * (NLG + 4):N * (NLG + 5)]
    a0 = SW[N * (NLG + 5):N * (NLG + 6)]
    b0 = SW[N * (NLG + 6):N * (NLG + 7)]
    pin = SW[N * (NLG + 7):N * (NLG + 8)]
    r = SW[N * (NLG + 8):N * (NLG + 8) + 6]
    W = SW[N * (NLG + 8) + 6:N * (NLG + 8) + 54]
    _limit_fill(P, N, NA, C, b, a_meas, b_meas, G, wc2, a0, b0)
    if not _limit_start(G, NA, wc2, a0, b0, F, out_a, out_b, out_T, fixed, pin, resolve_off):
        return
    s = P[V_SCALE * C + b]
    for _ in range(2 * NA):
        _limit_residual(G, NA, fixed, out_a, out_b, out_T, w6, s, r)
        _limit_solve(G, NA, fixed, pin, wc2, s, r, W, F)
        for i in range(NA):
            if fixed[i] != 1.0:
                out_a[i], out_b[i], out_T[i] = recover(P, i, N, C, b, F[3 * i], F[3 * i + 1], F[3 * i + 2],
                                                       ra[i], rb[i])
        if not _limit_check(G, NA, F, out_a, out_b, out_T, fixed, pin):
            break


@nb.njit(forceinline=True, **_LEAF)
def _limit_fill(P, N, NA, C, b, a_meas, b_meas, G, wc2, a0, b0):
    """The limits' geometry ``G`` (``NLG`` per rotor), weights ``wc2`` and held angles of vehicle ``b``."""
    for i in range(NA):
        def p(f):
            return P[(NV + f * N) * C + i * C + b]
        o = i * NLG
        wc = p(R_WCOL)
        wc2[i] = wc * wc
        at, bt = p(R_ATILT) > 0.5, p(R_BTILT) > 0.5
        a0[i] = a_meas[i] if at else p(R_AFIX)
        b0[i] = b_meas[i] if bt else p(R_BFIX)
        G[o + LG_ATILT], G[o + LG_BTILT] = p(R_ATILT), p(R_BTILT)
        G[o + LG_AMIN], G[o + LG_AMAX], G[o + LG_BMIN], G[o + LG_BMAX] = p(R_AMIN), p(R_AMAX), p(R_BMIN), p(R_BMAX)
        G[o + LG_TMAX] = p(R_TMAX)
        G[o + LG_TMIN] = -p(R_TMAX) if p(R_BIDIR) > 0.5 else 0.0
        G[o + LG_C], G[o + LG_AFIX], G[o + LG_BFIX] = p(R_C), p(R_AFIX), p(R_BFIX)
        for j in range(9):
            G[o + LG_RBA + j] = p(R_RBA + j)
            G[o + LG_E + j] = 0.0
        for j in range(3):
            G[o + LG_RHO + j] = p(R_RHO + j)
        kind = p(R_AK)
        if kind == KIND_BOTH:
            G[o + LG_NE] = 3.0
            G[o + LG_E], G[o + LG_E + 4], G[o + LG_E + 8] = 1.0, 1.0, 1.0
        else:
            ne = 1 if kind == KIND_FIXED else 2
            G[o + LG_NE] = float(ne)
            for j in range(3 * ne):
                G[o + LG_E + j] = p(R_E + j)


@nb.njit(**_LEAF)
def _present(P, N, NA, C, b, Z, w6, am, bm, oa, ob, oT, SW, ux, uy, uz):
    """Twin of ``ExactAllocator.allocate_present`` for vehicle ``b`` with a rotor out (``R_WCOL`` 0):
    the out rotors' wrench at the servos' angles ``am, bm`` and the measured speeds (``Z``) taken
    from ``w6`` (in place), the angles of the rest from ``present_solve`` within the ``limits``,
    then the thrusts fitted along the present directions (``present_fit``; ``u`` the world's up in
    body axes)."""
    G = SW[0:N * NLG]
    wc2 = SW[N * (NLG + 4):N * (NLG + 5)]
    a0 = SW[N * (NLG + 5):N * (NLG + 6)]
    b0 = SW[N * (NLG + 6):N * (NLG + 7)]
    o = N * (NLG + 8) + 54
    Tm = SW[o:o + N]
    PW = SW[o + N:o + N + 6 * N + N * N + 3 * N + 6]
    _limit_fill(P, N, NA, C, b, am, bm, G, wc2, a0, b0)
    for i in range(NA):
        w = Z[(13 + 4 * N) * C + i * C + b]
        Tm[i] = P[(NV + R_K * N) * C + i * C + b] * w * abs(w)
    _coast_wrench(G, NA, wc2, a0, b0, Tm, w6)
    F = SW[N * NLG:N * (NLG + 3)]
    r = SW[N * (NLG + 8):N * (NLG + 8) + 6]
    W = SW[N * (NLG + 8) + 6:N * (NLG + 8) + 54]
    s = P[V_SCALE * C + b]
    for j in range(6):
        r[j] = w6[j] if j < 3 else s * w6[j]
    _present_solve(G, NA, wc2, a0, b0, P[V_FTURN * C + b], s, r, W, F)
    for i in range(NA):
        oa[i], ob[i], oT[i] = a0[i], b0[i], 0.0
        if wc2[i] != 0.0:
            oa[i], ob[i], oT[i] = recover(P, i, N, C, b, F[3 * i], F[3 * i + 1], F[3 * i + 2], am[i], bm[i])
    limits(P, N, NA, C, b, w6, am, bm, am, bm, oa, ob, oT, SW, False)
    _limit_fill(P, N, NA, C, b, am, bm, G, wc2, a0, b0)
    nu = math.sqrt(ux * ux + uy * uy + uz * uz)
    _present_fit(G, NA, wc2, a0, b0, ux / nu, uy / nu, uz / nu, P[V_FPW * C + b], P[V_SCALE * C + b], w6, oT, PW)


@nb.njit(**_LEAF)
def allocate_exact(P, N, NA, C, b, w6, a_meas, b_meas, out_a, out_b, out_T, SW):
    """Twin of ``ExactAllocator.solve`` for a constant lever (``f_i = Y_i w``, then ``limits``) for
    vehicle ``b``; ``SW`` scratch (``sw_fields(N)``)."""
    def p(i, f):
        return P[(NV + f * N) * C + i * C + b]
    F = SW[N * NLG:N * (NLG + 3)]
    for i in range(NA):
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        for j in range(6):
            f0 += p(i, R_Y + j) * w6[j]
            f1 += p(i, R_Y + 6 + j) * w6[j]
            f2 += p(i, R_Y + 12 + j) * w6[j]
        F[3 * i], F[3 * i + 1], F[3 * i + 2] = f0, f1, f2
        out_a[i], out_b[i], out_T[i] = recover(P, i, N, C, b, f0, f1, f2, a_meas[i], b_meas[i])
    limits(P, N, NA, C, b, w6, a_meas, b_meas, a_meas, b_meas, out_a, out_b, out_T, SW, True)


@nb.njit(**_OPT)
def allocate_paper(P, N, NA, C, b, w6, a_meas, b_meas, out_a, out_b, out_T, SW):
    """Twin of ``PaperAllocator._one`` for vehicle ``b``, then ``limits`` (it allocates, so it is
    kept apart from the kernels compiled without reference counting); ``SW`` scratch (``sw_fields(N)``)."""
    def p(i, f):
        return P[(NV + f * N) * C + i * C + b]
    nF = math.sqrt(w6[0] ** 2 + w6[1] ** 2 + w6[2] ** 2)
    A = np.empty((6, NA))
    dirs = np.empty((NA, 3))
    for i in range(NA):
        a = a_meas[i] if p(i, R_ATILT) > 0.5 else p(i, R_AFIX)
        bb = b_meas[i] if p(i, R_BTILT) > 0.5 else p(i, R_BFIX)
        if nF > 0.0:
            u0, u1, u2 = w6[0] / nF, w6[1] / nF, w6[2] / nF
            v = np.empty(3)
            for r in range(3):   # R_BA^T u
                v[r] = p(i, R_RBA + r) * u0 + p(i, R_RBA + 3 + r) * u1 + p(i, R_RBA + 6 + r) * u2
            t = np.empty(3)
            for r in range(3):
                t[r] = p(i, R_PROJ + 3 * r) * v[0] + p(i, R_PROJ + 3 * r + 1) * v[1] + p(i, R_PROJ + 3 * r + 2) * v[2]
            nt = math.sqrt(t[0] ** 2 + t[1] ** 2 + t[2] ** 2)
            if nt > AXIS_TOL:
                a, bb, _ = recover(P, i, N, C, b, t[0] / nt, t[1] / nt, t[2] / nt, a, bb)
        out_a[i], out_b[i] = a, bb
        d0, d1, d2 = -math.cos(bb), math.cos(a) * math.sin(bb), math.sin(a) * math.sin(bb)
        dirs[i, 0], dirs[i, 1], dirs[i, 2] = d0, d1, d2
        D = np.empty(3)
        for r in range(3):
            D[r] = p(i, R_RBA + 3 * r) * d0 + p(i, R_RBA + 3 * r + 1) * d1 + p(i, R_RBA + 3 * r + 2) * d2
        rho0, rho1, rho2 = p(i, R_RHO), p(i, R_RHO + 1), p(i, R_RHO + 2)
        c = p(i, R_C)
        sc = P[V_SCALE * C + b]
        wc = p(i, R_WCOL)
        A[0, i], A[1, i], A[2, i] = D[0] * wc, D[1] * wc, D[2] * wc
        A[3, i] = sc * (rho1 * D[2] - rho2 * D[1] + c * D[0]) * wc
        A[4, i] = sc * (rho2 * D[0] - rho0 * D[2] + c * D[1]) * wc
        A[5, i] = sc * (rho0 * D[1] - rho1 * D[0] + c * D[2]) * wc
    Ap = np.linalg.pinv(A, rcond=1e-10)
    sw = np.empty(6)
    sc = P[V_SCALE * C + b]
    for j in range(6):
        sw[j] = w6[j] if j < 3 else sc * w6[j]
    F = SW[N * NLG:N * (NLG + 3)]
    ra, rb = np.empty(NA), np.empty(NA)
    for i in range(NA):
        s = 0.0
        for j in range(6):
            s += Ap[i, j] * sw[j]
        t = p(i, R_WCOL) * s
        F[3 * i], F[3 * i + 1], F[3 * i + 2] = t * dirs[i, 0], t * dirs[i, 1], t * dirs[i, 2]
        ra[i], rb[i] = out_a[i], out_b[i]
        out_a[i], out_b[i], out_T[i] = recover(P, i, N, C, b, t * dirs[i, 0], t * dirs[i, 1], t * dirs[i, 2],
                                               out_a[i], out_b[i])
    limits(P, N, NA, C, b, w6, a_meas, b_meas, ra, rb, out_a, out_b, out_T, SW, False)


@nb.njit(forceinline=True, **_OPT)
def _qmul(px, py, pz, pw, qx, qy, qz, qw):
    return (pw * qx + px * qw + py * qz - pz * qy, pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw, pw * qw - px * qx - py * qy - pz * qz)


@nb.njit(forceinline=True, **_OPT)
def _rotvec_exp(r0, r1, r2):
    """The unit quaternion of the rotation vector ``r`` (twin of ``estimator.rotvec_exp``); below
    2 rad by the series of ``sin(th / 2) / th`` and ``cos(th / 2)`` in ``th^2`` (truncation below
    1e-17; per vehicle, as ``_lead_coeffs``: a step's rotation is a milliradian)."""
    y = r0 * r0 + r1 * r1 + r2 * r2
    if y <= 4.0:
        z = 0.25 * y
        s = 0.5 + 0.5 * z * sin_tail_nb(z)
        return s * r0, s * r1, s * r2, 1.0 + z * cos_tail_nb(z)
    th = math.sqrt(y)
    sh, ch = sincos(0.5 * th)
    s = sh / th
    return s * r0, s * r1, s * r2, ch


@nb.njit(forceinline=True, **_LEAF)
def _propagate(Y, P, b, C, dt, ES):
    """``estimate``'s step between samples for vehicle ``b`` into ``ES`` fields 18..27 (p, q,
    v_W): attitude by the mean gyro, velocity and position by the accelerometer; the gyro kept
    for the next step."""
    def y(f):
        return Y[f * C + b]
    gx, gy, gz = y(7), y(8), y(9)
    w0 = (y(Y_EW) + gx) / 2 - y(Y_EBG)
    w1 = (y(Y_EW + 1) + gy) / 2 - y(Y_EBG + 1)
    w2 = (y(Y_EW + 2) + gz) / 2 - y(Y_EBG + 2)
    qx, qy, qz, qw = y(Y_EQ), y(Y_EQ + 1), y(Y_EQ + 2), y(Y_EQ + 3)
    f0, f1, f2 = y(10) - y(Y_EBA), y(11) - y(Y_EBA + 1), y(12) - y(Y_EBA + 2)
    aW0 = (1 - 2 * (qy * qy + qz * qz)) * f0 + 2 * (qx * qy - qz * qw) * f1 + 2 * (qx * qz + qy * qw) * f2
    aW1 = 2 * (qx * qy + qz * qw) * f0 + (1 - 2 * (qx * qx + qz * qz)) * f1 + 2 * (qy * qz - qx * qw) * f2
    aW2 = (2 * (qx * qz - qy * qw) * f0 + 2 * (qy * qz + qx * qw) * f1 + (1 - 2 * (qx * qx + qy * qy)) * f2
           - P[V_G * C + b])
    ex, ey, ez, ew = _rotvec_exp(w0 * dt, w1 * dt, w2 * dt)
    qx, qy, qz, qw = _qmul(qx, qy, qz, qw, ex, ey, ez, ew)
    iq = 1.0 / math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    v0, v1, v2 = y(Y_EV), y(Y_EV + 1), y(Y_EV + 2)
    n0, n1, n2 = v0 + aW0 * dt, v1 + aW1 * dt, v2 + aW2 * dt
    ES[18 * C + b] = y(Y_EP) + (v0 + n0) * dt / 2
    ES[19 * C + b] = y(Y_EP + 1) + (v1 + n1) * dt / 2
    ES[20 * C + b] = y(Y_EP + 2) + (v2 + n2) * dt / 2
    ES[21 * C + b] = qx * iq
    ES[22 * C + b] = qy * iq
    ES[23 * C + b] = qz * iq
    ES[24 * C + b] = qw * iq
    ES[25 * C + b] = n0
    ES[26 * C + b] = n1
    ES[27 * C + b] = n2
    Y[Y_EW * C + b], Y[(Y_EW + 1) * C + b], Y[(Y_EW + 2) * C + b] = gx, gy, gz


@nb.njit(forceinline=True, **_LEAF)
def _correct_chunk(C, k, P, Y, D, T, dt, cs, ES, b0, b1, pose_every):
    """``estimate``'s correction at a pose step for vehicles ``b0 <= b < b1`` of the chunk (``Y``
    p, q the raw sample, the ring updated to step ``k``): the errors against the ring's entry of
    the sample's step ``cs``, then the entries of the steps since that are read again, in loops
    across vehicles.  ``ES`` fields 18..33 keep ``kp e_p``, ``kv e_p``, ``dq``, ``e_th`` and
    ``e_p`` for the biases.

    The reference corrects every entry from the sample's step ``c = k - D`` to ``k``; an entry
    is read again only as a later sample's ``c`` (at ``k + pose_every`` the first) or as the
    estimate (``k``), and the ring overwrites the others first, so the steps before
    ``min(k, k + pose_every - D)`` are left out: the same results, and with the preset's
    ``pose_every = D`` one entry instead of ``D + 1``."""
    n = D + 1
    c = max(k - D, 0)
    live = min(k, max(c, k + pose_every - D))
    rc = Y_ERING + 10 * cs
    for b in range(b0, b1):
        ep0 = Y[b] - Y[rc * C + b]
        ep1 = Y[C + b] - Y[(rc + 1) * C + b]
        ep2 = Y[2 * C + b] - Y[(rc + 2) * C + b]
        ex, ey, ez, ew = _qmul(Y[3 * C + b], Y[4 * C + b], Y[5 * C + b], Y[6 * C + b], -Y[(rc + 3) * C + b],
                               -Y[(rc + 4) * C + b], -Y[(rc + 5) * C + b], Y[(rc + 6) * C + b])
        nv = math.sqrt(ex * ex + ey * ey + ez * ez)
        sg = -1.0 if ew < 0 else 1.0
        fac = 2.0 * atan2v(nv, abs(ew)) / (1.0 if nv == 0.0 else nv) * sg     # 0 where nv = 0
        t0, t1, t2 = fac * ex, fac * ey, fac * ez
        kq = P[V_KQ * C + b]
        dx, dy, dz, dw = _rotvec_exp(kq * t0, kq * t1, kq * t2)
        kp = P[V_KPOS * C + b]
        kv = P[V_KVEL * C + b] / T
        ES[18 * C + b], ES[19 * C + b], ES[20 * C + b] = kp * ep0, kp * ep1, kp * ep2
        ES[21 * C + b], ES[22 * C + b], ES[23 * C + b] = kv * ep0, kv * ep1, kv * ep2
        ES[24 * C + b], ES[25 * C + b], ES[26 * C + b], ES[27 * C + b] = dx, dy, dz, dw
        ES[28 * C + b], ES[29 * C + b], ES[30 * C + b] = t0, t1, t2
        ES[31 * C + b], ES[32 * C + b], ES[33 * C + b] = ep0, ep1, ep2
    rs = live % n
    for s in range(live, k + 1):
        ts = (s - c) * dt
        r = Y_ERING + 10 * rs
        for f in range(3):
            for b in range(b0, b1):
                Y[(r + f) * C + b] = Y[(r + f) * C + b] + ES[(18 + f) * C + b] + ES[(21 + f) * C + b] * ts
                Y[(r + 7 + f) * C + b] = Y[(r + 7 + f) * C + b] + ES[(21 + f) * C + b]
        for b in range(b0, b1):
            rx, ry, rz, rw = _qmul(ES[24 * C + b], ES[25 * C + b], ES[26 * C + b], ES[27 * C + b], Y[(r + 3) * C + b],
                                   Y[(r + 4) * C + b], Y[(r + 5) * C + b], Y[(r + 6) * C + b])
            Y[(r + 3) * C + b], Y[(r + 4) * C + b], Y[(r + 5) * C + b], Y[(r + 6) * C + b] = rx, ry, rz, rw
        rs = rs + 1 if rs + 1 < n else 0


@nb.njit(forceinline=True, **_LEAF)
def _correct_biases(C, P, Y, T, ES, b0, b1, t):
    """The bias step of ``estimate``'s correction for vehicles ``b0 <= b < b1``, from
    ``_correct_chunk``'s ``e_th`` and ``e_p`` and the corrected attitude, at time ``t`` (s)."""
    for b in range(b0, b1):
        t0, t1, t2 = ES[28 * C + b], ES[29 * C + b], ES[30 * C + b]
        ep0, ep1, ep2 = ES[31 * C + b], ES[32 * C + b], ES[33 * C + b]
        kg = P[V_KBG * C + b] / T
        ks = P[V_KBAS * C + b]
        ka = (ks + (P[V_KBA * C + b] - ks) * math.exp(-t / P[V_KBAT * C + b])) / (T * T)
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = _rot(Y[Y_EQ * C + b], Y[(Y_EQ + 1) * C + b],
                                                           Y[(Y_EQ + 2) * C + b], Y[(Y_EQ + 3) * C + b])
        Y[Y_EBG * C + b] -= kg * (R00 * t0 + R10 * t1 + R20 * t2)
        Y[(Y_EBG + 1) * C + b] -= kg * (R01 * t0 + R11 * t1 + R21 * t2)
        Y[(Y_EBG + 2) * C + b] -= kg * (R02 * t0 + R12 * t1 + R22 * t2)
        Y[Y_EBA * C + b] -= ka * (R00 * ep0 + R10 * ep1 + R20 * ep2)
        Y[(Y_EBA + 1) * C + b] -= ka * (R01 * ep0 + R11 * ep1 + R21 * ep2)
        Y[(Y_EBA + 2) * C + b] -= ka * (R02 * ep0 + R12 * ep1 + R22 * ep2)


@nb.njit(**_LEAF)
def estimate(tag, k, P, Y, D, pose_every, dt, ES):
    """The delay-compensating filter at step ``k`` (twin of ``control.estimator.DelayEstimator.update``)
    for vehicles with ``V_EST``, after ``sense``: from the raw pose (``Y`` p, q at a pose step), the
    gyro and the previous accelerometer sample; writes the estimate over ``Y``'s p, q and v_hat_W.
    ``ES`` (``BIAS``) fields 18..33 are scratch for the propagation (18..27) and a chunk's pose
    correction (free once ``sense`` has drawn the sample)."""
    C = len(tag[0])
    n = D + 1
    T = pose_every * dt
    pose = k % pose_every == 0
    slot = k % n
    # ring slot of the step the pose sample was taken at, c = max(k - D, 0)
    cs = 0 if k < D else (slot + 1 if slot + 1 < n else 0)
    if C > 1 and k > 0:
        # every vehicle on and not estimated yet: the chunk steps in loops across vehicles that
        # vectorise (into ES, then into the ring: a write at the ring's run-time slot in the
        # loop that reads Y would keep it scalar); at a pose step the correction too
        plain = True
        for b in range(C):
            plain &= (P[V_EST * C + b] > 0.5) & (Y[Y_EK * C + b] != k + 1)
        if plain:
            for b in range(C):
                Y[Y_EK * C + b] = k + 1
                _propagate(Y, P, b, C, dt, ES)
            for f in range(10):
                for b in range(C):
                    Y[(Y_ERING + 10 * slot + f) * C + b] = ES[(18 + f) * C + b]
            if pose:
                _correct_chunk(C, k, P, Y, D, T, dt, cs, ES, 0, C, pose_every)
            for f in range(10):
                for b in range(C):
                    Y[(Y_EP + f) * C + b] = Y[(Y_ERING + 10 * slot + f) * C + b]
            for f in range(7):
                for b in range(C):
                    Y[f * C + b] = Y[(Y_EP + f) * C + b]
            for f in range(3):
                for b in range(C):
                    Y[(13 + f) * C + b] = Y[(Y_EV + f) * C + b]
            if pose:
                _correct_biases(C, P, Y, T, ES, 0, C, k * dt)
            return
    for b in range(C):
        if P[V_EST * C + b] < 0.5:
            continue
        if Y[Y_EK * C + b] == k + 1:
            # the step was estimated already (the Python-controller path senses its last step
            # twice): restore the estimate over the raw sample
            for f in range(7):
                Y[f * C + b] = Y[(Y_EP + f) * C + b]
            for f in range(3):
                Y[(13 + f) * C + b] = Y[(Y_EV + f) * C + b]
            continue
        Y[Y_EK * C + b] = k + 1

        def y(f):
            return Y[f * C + b]

        def ring(r, f):
            return (Y_ERING + 10 * r + f) * C + b
        gx, gy, gz = y(7), y(8), y(9)
        if k == 0:
            for f in range(7):
                Y[(Y_EP + f) * C + b] = y(f)
                Y[ring(0, f)] = y(f)
            for f in range(3):
                Y[(Y_EV + f) * C + b] = 0.0
                Y[ring(0, 7 + f)] = 0.0
                Y[(Y_EBG + f) * C + b] = 0.0
                Y[(Y_EBA + f) * C + b] = 0.0
                Y[(13 + f) * C + b] = 0.0
            Y[Y_EW * C + b], Y[(Y_EW + 1) * C + b], Y[(Y_EW + 2) * C + b] = gx, gy, gz
            continue
        _propagate(Y, P, b, C, dt, ES)
        for f in range(10):
            Y[ring(slot, f)] = ES[(18 + f) * C + b]
        if pose:
            _correct_chunk(C, k, P, Y, D, T, dt, cs, ES, b, b + 1, pose_every)
        for f in range(10):
            Y[(Y_EP + f) * C + b] = Y[ring(slot, f)]
        for f in range(7):
            Y[f * C + b] = Y[ring(slot, f)]
        for f in range(3):
            Y[(13 + f) * C + b] = Y[ring(slot, 7 + f)]
        if pose:
            _correct_biases(C, P, Y, T, ES, b, b + 1, k * dt)


@nb.njit(forceinline=True, **_OPT)
def _lead_coeffs(u0, u1, u2):
    """``(s, c)`` of ``_lead_apply`` for the rotation vector ``u``: ``sin th / th`` and
    ``2 sin^2(th / 2) / th^2``, finite at ``th = 0`` (where the rotation leaves ``f`` as it is);
    below 1 rad by their series in ``th^2`` (truncation below 1e-17; a vehicle's branch taken
    alike alone and in a chunk, whose loop computes both sides: one vehicle skips two sines)."""
    y = u0 * u0 + u1 * u1 + u2 * u2
    if y <= 1.0:
        sh = 1.0 + 0.25 * y * sin_tail_nb(0.25 * y)      # sin(th / 2) / (th / 2)
        return 1.0 + y * sin_tail_nb(y), 0.5 * sh * sh
    th = math.sqrt(y)
    ths = 1.0 if th == 0.0 else th
    sh, _ = sincos(0.5 * ths)
    st, _ = sincos(ths)
    return st / ths, 2.0 * sh * sh / (ths * ths)


@nb.njit(forceinline=True, **_OPT)
def _lead_apply(s, c, f0, f1, f2, u0, u1, u2):
    """``expm([u]x)^T f`` by Rodrigues from ``_lead_coeffs`` (twin of ``control.controller.lead_rotate``)."""
    a0, a1, a2 = u1 * f2 - u2 * f1, u2 * f0 - u0 * f2, u0 * f1 - u1 * f0
    b0, b1, b2 = u1 * a2 - u2 * a1, u2 * a0 - u0 * a2, u0 * a1 - u1 * a0
    return f0 - s * a0 + c * b0, f1 - s * a1 + c * b1, f2 - s * a2 + c * b2


@nb.njit(forceinline=True, **_LEAF)
def _pid(j, b, C, P, S, e, rate, dt, run):
    """PID axis ``j`` of vehicle ``b`` (``control.pid``): the output; the state is kept where ``run`` is false."""
    imax = P[(V_IMAX + j) * C + b]
    integral = min(max(S[j * C + b] + e * dt, -imax), imax)
    tau = P[(V_TAU + j) * C + b]
    a = tau / (tau + dt)
    deriv = a * S[(12 + j) * C + b] + (1.0 - a) * rate
    out = P[(V_KP + j) * C + b] * e + P[(V_KI + j) * C + b] * integral + P[(V_KD + j) * C + b] * deriv
    S[j * C + b] = integral if run else S[j * C + b]
    S[(6 + j) * C + b] = e if run else S[(6 + j) * C + b]
    S[(12 + j) * C + b] = deriv if run else S[(12 + j) * C + b]
    return out


@nb.njit(**_LEAF)
def _rotor_torque(N, NA, C, b, X, fa, fb, fw, P):
    """Vehicle ``b``'s rotors' torque ``r x T n + spin b w|w| n`` (``model.kinematics.rotor_moments``
    summed; no gyroscopic, reaction or motor-acceleration term) at the angles and speeds in ``X``'s
    fields ``fa + i``, ``fb + i``, ``fw + i`` (the plant's ``Z``: 13, 13 + 2N, 13 + 4N; the held
    commands ``U``: 0, N, 2N); ``_rotor``'s geometry."""
    mx = 0.0
    my = 0.0
    mz = 0.0
    for i in range(NA):
        def p(f):
            return P[(NV + f * N) * C + i * C + b]
        sa, ca = sincos(X[(fa + i) * C + b])
        sb, cb = sincos(X[(fb + i) * C + b])
        w = X[(fw + i) * C + b]
        r00, r10, r20 = p(R_RBA), p(R_RBA + 3), p(R_RBA + 6)
        gx, gy, gz = ca * p(R_RBA + 1) + sa * p(R_RBA + 2), ca * p(R_RBA + 4) + sa * p(R_RBA + 5), ca * p(R_RBA + 7) + sa * p(R_RBA + 8)
        hx, hy, hz = sa * p(R_RBA + 1) - ca * p(R_RBA + 2), sa * p(R_RBA + 4) - ca * p(R_RBA + 5), sa * p(R_RBA + 7) - ca * p(R_RBA + 8)
        Dx, Dy, Dz = sb * gx - cb * r00, sb * gy - cb * r10, sb * gz - cb * r20
        l0, l2 = p(R_LP), p(R_LP + 2)
        ax = p(R_L) - (cb * l0 + sb * l2)
        m1 = p(R_L + 1) + p(R_LP + 1)
        m2 = p(R_L + 2) + (sb * l0 - cb * l2)
        rx = p(R_OFF) + ax * r00 + m2 * gx + m1 * hx
        ry = p(R_OFF + 1) + ax * r10 + m2 * gy + m1 * hy
        rz = p(R_OFF + 2) + ax * r20 + m2 * gz + m1 * hz
        ww = w * abs(w)
        T = p(R_K) * ww
        Q = p(R_SPIN) * p(R_B) * ww
        mx += (ry * Dz - rz * Dy) * T + Q * Dx
        my += (rz * Dx - rx * Dz) * T + Q * Dy
        mz += (rx * Dy - ry * Dx) * T + Q * Dz
    return mx, my, mz


@nb.njit(**_LEAF)
def rotor_torques(tag, Z, P, U, TQ):
    """``TQ`` (6 C) for ``control_update``'s torque estimate and actuators' shortfall: every vehicle's
    rotors' torque at the plant's servo angles and motor speeds, then at the last allocation's held
    commands (``_rotor_torque``); a plug-in (``TAB[3]``), before each control update of a flight
    with either."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    for b in range(C):
        TQ[b], TQ[C + b], TQ[2 * C + b] = _rotor_torque(N, NA, C, b, Z, 13, 13 + 2 * N, 13 + 4 * N, P)
        if P[V_FMDON * C + b] > 0.5:
            # a rotor out: against the torque the present-state allocation was asked for (faults_update),
            # which counts the out rotor's coasting share; its commands (speed 0, angles it cannot reach
            # at once) would count that share a second time
            TQ[3 * C + b], TQ[4 * C + b], TQ[5 * C + b] = P[V_FMD * C + b], P[(V_FMD + 1) * C + b], P[(V_FMD + 2) * C + b]
        else:
            TQ[3 * C + b], TQ[4 * C + b], TQ[5 * C + b] = _rotor_torque(N, NA, C, b, U, 0, N, 2 * N, P)


@nb.njit(**_LEAF)
def allocate_chunk(tag, Z, P, U, status, CW, W6, FAST, SAT):
    """``control_update``'s exact allocation of the chunk's wrenches ``W6`` into the held commands,
    then the E block: a kernel of its own, as the two in one function took LLVM more than twice
    as long to compile as each alone (the first flight compiles it in the helper process, beside
    ``control_update``)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    w6, am, bm = CW[0:6], CW[6:6 + N], CW[6 + N:6 + 2 * N]
    oa, ob, oT = CW[6 + 2 * N:6 + 3 * N], CW[6 + 3 * N:6 + 4 * N], CW[6 + 4 * N:6 + 5 * N]
    SW = CW[6 + 5 * N + 6 * C:6 + 5 * N + 6 * C + sw_fields(N)]
    # a vehicle whose rotors all have two tilting joints and a one-way motor is allocated in the
    # loop across rotors and vehicles (``_recover_both``), any other by ``allocate_exact``: decided
    # per vehicle, so that its allocation does not depend on the other vehicles of its chunk
    for j in range(NA * C):
        SAT[j] = 0.0
    n_fast = 0
    for b in range(C):
        ok = 1.0
        for i in range(NA):
            j = i * C + b
            ok = ok if (P[(NV + R_AK * N) * C + j] == KIND_BOTH and P[(NV + R_BIDIR * N) * C + j] < 0.5
                      and P[(NV + R_ATILT * N) * C + j] > 0.5 and P[(NV + R_BTILT * N) * C + j] > 0.5) else 0.0
        FAST[b] = ok
        n_fast += 1 if ok > 0.5 else 0
    if n_fast > 0:
        for i in range(NA):
            Zi, Pi, Ui, i0 = _at(Z, i * C), _at(P, i * C), _at(U, i * C), i * C  # the rotor's slot (``_rotor``)
            for b in range(C):
                def p(f):
                    return Pi[(NV + f * N) * C + b]
                f0 = 0.0
                f1 = 0.0
                f2 = 0.0
                for j in range(6):
                    f0 += p(R_Y + j) * W6[j * C + b]
                    f1 += p(R_Y + 6 + j) * W6[j * C + b]
                    f2 += p(R_Y + 12 + j) * W6[j * C + b]
                a, bb, T = _recover_both(Zi[(13) * C + b], Zi[(13 + 2 * N) * C + b], f0, f1, f2,
                                         p(R_AMIN), p(R_AMAX), p(R_BMIN), p(R_BMAX))
                omega = (1.0 if T > 0 else 0.0) * math.sqrt(T / p(R_K))
                # outside the travel or the cap, or switched off: the vehicle takes ``allocate_exact``'s limits
                out = ((a < p(R_AMIN) - ANGLE_TOL) | (a > p(R_AMAX) + ANGLE_TOL) | (bb < p(R_BMIN) - ANGLE_TOL)
                       | (bb > p(R_BMAX) + ANGLE_TOL) | (T > p(R_TMAX) * (1.0 + 1e-12)) | (p(R_WCOL) == 0.0))
                _st(SAT, i0 + b, 1.0 if out else 0.0)
                run = (status[b] == RUNNING) & (FAST[b] > 0.5)
                _st(U, i0 + b, a if run else Ui[b])
                _st(U, i0 + (N) * C + b, bb if run else Ui[(N) * C + b])
                _st(U, i0 + (2 * N) * C + b, omega if run else Ui[(2 * N) * C + b])
    n_sat = 0
    for b in range(C):
        for i in range(1, NA):
            SAT[b] = max(SAT[b], SAT[i * C + b])
        n_sat += 1 if SAT[b] > 0.5 else 0
    if n_fast < C or n_sat > 0:
        for b in range(C):
            if status[b] != RUNNING or (FAST[b] > 0.5 and SAT[b] < 0.5):
                continue
            out = False
            for i in range(NA):
                out = out or P[(NV + R_WCOL * N) * C + i * C + b] == 0.0
            if out and P[V_FPRES * C + b] > 0.5:
                # a rotor out: the present-state allocation's plug-in allocates (faults_update)
                for j in range(6):
                    CW[6 + 5 * N + j * C + b] = W6[j * C + b]
                continue
            _gather(N, NA, C, b, Z, W6, w6, am, bm)
            allocate_exact(P, N, NA, C, b, w6, am, bm, oa, ob, oT, SW)
            _hold(N, NA, C, b, P, U, oa, ob, oT)
    esc(tag, Z, P, U)


_via_allocate_chunk = _by_address(allocate_chunk)


@nb.njit(**_LEAF)
def control_update(tag, k, Z, P, REFT, ref_row, S, Y, U, dt, sensors, method, status, CW, W6, DA, FAST, SAT, TQ,
                   mass_plug, alloc):
    """The built-in controller (twin of ``Controller.step`` with every feed-forward term, then
    the E block ``plant.esc.speed_to_voltage``), from the measurement (or the true state).
    ``CW`` (``cw_fields(N, C)``) is scratch, allocated by the caller once per run, and so are the
    chunk's wrenches ``W6`` (6 C), rotor-drag matrices ``DA`` (6 C) and allocation flags ``FAST``
    (C) and ``SAT`` (N C, per rotor: one flag per vehicle written by every rotor would be carried
    across one vehicle's loop over rotors and keep it scalar), and it reads the rotors' torques ``TQ``
    (6 C: at the plant's actuators, at the held commands; ``rotor_torques``, 0 without a torque estimate):
    arrays of their own, not slices of one, so that LLVM knows the loops
    across a chunk's vehicles free of overlaps (a loop of a few iterations that would need a run-time
    overlap check stays scalar: the fast allocation across 8 vehicles cost 7 times more).  Every
    vehicle's wrench first, in a branch-free loop across the chunk (it vectorises; a vehicle
    that stopped keeps its PID state), then the allocation: across rotors and vehicles at once
    when every rotor of the chunk has two tilting joints and a one-way motor
    (``_recover_both``), else vehicle by vehicle (``allocate_exact``).  ``mass_plug``: the moving
    mass distribution's plug-in (``moving_mass``, 0: none), whose feed-forward of the moving parts
    the wrench of a vehicle with ``V_PFF`` takes before the allocation; ``alloc`` the address of
    ``allocate_chunk``."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    # CW: one vehicle's wrench (6), its servo angles and its allocated angles and thrusts (N each),
    # the chunk's wrenches for the paper allocator (6 C), the limits' scratch (sw_fields(N)); sliced
    # in each kernel, as a helper compiled without reference counting must not return arrays to one
    # that counts them
    SW = CW[6 + 5 * N + 6 * C:6 + 5 * N + 6 * C + sw_fields(N)]
    # at the plant's servo angles and motor speeds, for a chunk with a disturbance observer or
    # rotor drag only (two sines and cosines a rotor): the rotors' force (``model.kinematics.rotor_forces``
    # summed; W6 is its scratch until the vehicle's wrench is written) and the matrix
    # sum_i lambda_1 |w_i| (1 - n_i n_i^T) of the rotors' in-plane drag, whose product with the
    # velocity the drag feed-forward adds (a loop over rotors in the loop below would keep that
    # loop from vectorising across a chunk)
    used = False
    for b in range(C):
        used |= (P[V_DOB * C + b] > 0.5) | (P[V_RDRAG * C + b] != 0.0)
    for j in range(6):
        for b in range(C):
            W6[j * C + b] = 0.0
            DA[j * C + b] = 0.0
    if used:
        for i in range(NA):
            Zi, Pi = _at(Z, i * C), _at(P, i * C)  # the rotor's slot (``_rotor``)
            for b in range(C):
                def pr(f):
                    return Pi[(NV + f * N) * C + b]
                sa, ca = sincos(Zi[(13) * C + b])
                sb, cb = sincos(Zi[(13 + 2 * N) * C + b])
                w = Zi[(13 + 4 * N) * C + b]
                T = pr(R_K) * w * abs(w)
                nx = sb * (ca * pr(R_RBA + 1) + sa * pr(R_RBA + 2)) - cb * pr(R_RBA)
                ny = sb * (ca * pr(R_RBA + 4) + sa * pr(R_RBA + 5)) - cb * pr(R_RBA + 3)
                nz = sb * (ca * pr(R_RBA + 7) + sa * pr(R_RBA + 8)) - cb * pr(R_RBA + 6)
                W6[b] += T * nx
                W6[C + b] += T * ny
                W6[2 * C + b] += T * nz
                aw = P[V_RDRAG * C + b] * abs(w)
                DA[b] += aw * (1.0 - nx * nx)
                DA[C + b] += aw * (1.0 - ny * ny)
                DA[2 * C + b] += aw * (1.0 - nz * nz)
                DA[3 * C + b] -= aw * (nx * ny)
                DA[4 * C + b] -= aw * (nx * nz)
                DA[5 * C + b] -= aw * (ny * nz)
    if k == 0:
        for j in range(6):
            for b in range(C):
                run = status[b] == RUNNING
                S[j * C + b] = 0.0 if run else S[j * C + b]
                S[(12 + j) * C + b] = 0.0 if run else S[(12 + j) * C + b]
                S[(18 + j) * C + b] = 0.0 if run else S[(18 + j) * C + b]
        for j in range(6):
            for b in range(C):
                S[(30 + j) * C + b] = 0.0 if status[b] == RUNNING else S[(30 + j) * C + b]
    for b in range(C):
        run = status[b] == RUNNING
        def ref(f):
            return REFT[ref_row, f * C + b]
        px = Y[b] if sensors else Z[b]
        py = Y[C + b] if sensors else Z[C + b]
        pz = Y[2 * C + b] if sensors else Z[2 * C + b]
        qx = Y[3 * C + b] if sensors else Z[3 * C + b]
        qy = Y[4 * C + b] if sensors else Z[4 * C + b]
        qz = Y[5 * C + b] if sensors else Z[5 * C + b]
        qw = Y[6 * C + b] if sensors else Z[6 * C + b]
        wx = Y[7 * C + b] if sensors else Z[10 * C + b]
        wy = Y[8 * C + b] if sensors else Z[11 * C + b]
        wz = Y[9 * C + b] if sensors else Z[12 * C + b]
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = _rot(qx, qy, qz, qw)
        vx, vy, vz = Z[7 * C + b], Z[8 * C + b], Z[9 * C + b]
        vWx = Y[13 * C + b] if sensors else R00 * vx + R01 * vy + R02 * vz
        vWy = Y[14 * C + b] if sensors else R10 * vx + R11 * vy + R12 * vz
        vWz = Y[15 * C + b] if sensors else R20 * vx + R21 * vy + R22 * vz
        rx, ry, rz, rw = ref(9), ref(10), ref(11), ref(12)
        cx, cy, cz, cw = -qx, -qy, -qz, qw
        ex = cw * rx + cx * rw + cy * rz - cz * ry
        ey = cw * ry - cx * rz + cy * rw + cz * rx
        ez = cw * rz + cx * ry - cy * rx + cz * rw
        ew = cw * rw - cx * rx - cy * ry - cz * rz
        sgn = -1.0 if ew < 0 else 1.0
        u0 = _pid(0, b, C, P, S, ref(0) - px, ref(3) - vWx, dt, run)
        u1 = _pid(1, b, C, P, S, ref(1) - py, ref(4) - vWy, dt, run)
        u2 = _pid(2, b, C, P, S, ref(2) - pz, ref(5) - vWz, dt, run)
        u3 = _pid(3, b, C, P, S, 2.0 * sgn * ex, ref(13) - wx, dt, run)
        u4 = _pid(4, b, C, P, S, 2.0 * sgn * ey, ref(14) - wy, dt, run)
        u5 = _pid(5, b, C, P, S, 2.0 * sgn * ez, ref(15) - wz, dt, run)
        m = P[V_MASS * C + b]
        J = V_J * C + b
        d0, d1, d2 = ref(16), ref(17), ref(18)
        Jwx = P[J] * wx + P[J + C] * wy + P[J + 2 * C] * wz
        Jwy = P[J + 3 * C] * wx + P[J + 4 * C] * wy + P[J + 5 * C] * wz
        Jwz = P[J + 6 * C] * wx + P[J + 7 * C] * wy + P[J + 8 * C] * wz
        lead = P[V_LEAD * C + b]
        l0, l1, l2 = lead * wx, lead * wy, lead * wz
        ls, lc = _lead_coeffs(l0, l1, l2)
        vr0, vr1, vr2 = ref(3), ref(4), ref(5)
        g0, g1, g2 = _lead_apply(ls, lc, R00 * vr0 + R10 * vr1 + R20 * vr2, R01 * vr0 + R11 * vr1 + R21 * vr2,
                                 R02 * vr0 + R12 * vr1 + R22 * vr2, l0, l1, l2)
        dff = P[V_DFF * C + b] > 0.5
        # the drag fed forward: D g and every rotor's in-plane drag lambda_1 |w| (g - (g . n) n) at the
        # plant's servo angles and motor speeds (Controller.drag_feedforward), DA g
        ff0 = P[V_DRAG * C + b] * g0 + (DA[b] * g0 + DA[3 * C + b] * g1 + DA[4 * C + b] * g2)
        ff1 = P[(V_DRAG + 1) * C + b] * g1 + (DA[3 * C + b] * g0 + DA[C + b] * g1 + DA[5 * C + b] * g2)
        ff2 = P[(V_DRAG + 2) * C + b] * g2 + (DA[4 * C + b] * g0 + DA[5 * C + b] * g1 + DA[2 * C + b] * g2)
        # disturbance observer (control.controller): the accelerometer (less the estimator's bias)
        # against the rotors' force and the drag fed forward, the body rate's change against the
        # last update's torque
        dob = P[V_DOB * C + b] > 0.5
        upd = dob & (k > 0) & run
        aF, aM = P[V_DOBF * C + b], P[V_DOBM * C + b]
        sx = m * (Y[10 * C + b] - Y[Y_EBA * C + b]) - W6[b]
        sy = m * (Y[11 * C + b] - Y[(Y_EBA + 1) * C + b]) - W6[C + b]
        sz = m * (Y[12 * C + b] - Y[(Y_EBA + 2) * C + b]) - W6[2 * C + b]
        sx, sy, sz = (sx + ff0, sy + ff1, sz + ff2) if dff else (sx, sy, sz)
        dWx = aF * S[18 * C + b] + (1.0 - aF) * (R00 * sx + R01 * sy + R02 * sz)
        dWy = aF * S[19 * C + b] + (1.0 - aF) * (R10 * sx + R11 * sy + R12 * sz)
        dWz = aF * S[20 * C + b] + (1.0 - aF) * (R20 * sx + R21 * sy + R22 * sz)
        # the torque: the gyro's difference against the rotors' torque averaged over the step, through
        # two equal first-order stages (m_1 in S[30..32]); the rotors' torque 0 without a torque estimate
        Mrx, Mry, Mrz = TQ[b], TQ[C + b], TQ[2 * C + b]
        Max, May, Maz = TQ[3 * C + b], TQ[4 * C + b], TQ[5 * C + b]
        ax, ay, az = (wx - S[24 * C + b]) / dt, (wy - S[25 * C + b]) / dt, (wz - S[26 * C + b]) / dt
        tx = (P[J] * ax + P[J + C] * ay + P[J + 2 * C] * az + (wy * Jwz - wz * Jwy)) - 0.5 * (Mrx + S[27 * C + b])
        ty = (P[J + 3 * C] * ax + P[J + 4 * C] * ay + P[J + 5 * C] * az + (wz * Jwx - wx * Jwz)) - 0.5 * (Mry + S[28 * C + b])
        tz = (P[J + 6 * C] * ax + P[J + 7 * C] * ay + P[J + 8 * C] * az + (wx * Jwy - wy * Jwx)) - 0.5 * (Mrz + S[29 * C + b])
        m1x = aM * S[30 * C + b] + (1.0 - aM) * tx
        m1y = aM * S[31 * C + b] + (1.0 - aM) * ty
        m1z = aM * S[32 * C + b] + (1.0 - aM) * tz
        dMx = aM * S[21 * C + b] + (1.0 - aM) * m1x
        dMy = aM * S[22 * C + b] + (1.0 - aM) * m1y
        dMz = aM * S[23 * C + b] + (1.0 - aM) * m1z
        # the actuators' shortfall: their torque against the one last commanded, first order (S[33..35])
        aA = P[V_DOBA * C + b]
        sax = aA * S[33 * C + b] + (1.0 - aA) * (Mrx - Max)
        say = aA * S[34 * C + b] + (1.0 - aA) * (Mry - May)
        saz = aA * S[35 * C + b] + (1.0 - aA) * (Mrz - Maz)
        sax, say, saz = (sax, say, saz) if upd else (S[33 * C + b], S[34 * C + b], S[35 * C + b])
        dWx, dWy, dWz = (dWx, dWy, dWz) if upd else (S[18 * C + b], S[19 * C + b], S[20 * C + b])
        dMx, dMy, dMz = (dMx, dMy, dMz) if upd else (S[21 * C + b], S[22 * C + b], S[23 * C + b])
        FWx = (u0 + 0.0) + m * ref(6)
        FWy = (u1 + 0.0) + m * ref(7)
        FWz = (u2 + P[V_WEIGHT * C + b]) + m * ref(8)
        FWx, FWy, FWz = (FWx - dWx, FWy - dWy, FWz - dWz) if dob else (FWx, FWy, FWz)
        f0, f1, f2 = _lead_apply(ls, lc, R00 * FWx + R10 * FWy + R20 * FWz, R01 * FWx + R11 * FWy + R21 * FWz,
                                 R02 * FWx + R12 * FWy + R22 * FWz, l0, l1, l2)
        W6[b] = f0 + ff0 if dff else f0
        W6[C + b] = f1 + ff1 if dff else f1
        W6[2 * C + b] = f2 + ff2 if dff else f2
        W6[3 * C + b] = (u3 + (P[J] * d0 + P[J + C] * d1 + P[J + 2 * C] * d2)) + (wy * Jwz - wz * Jwy)
        W6[4 * C + b] = (u4 + (P[J + 3 * C] * d0 + P[J + 4 * C] * d1 + P[J + 5 * C] * d2)) + (wz * Jwx - wx * Jwz)
        W6[5 * C + b] = (u5 + (P[J + 6 * C] * d0 + P[J + 7 * C] * d1 + P[J + 8 * C] * d2)) + (wx * Jwy - wy * Jwx)
        W6[3 * C + b] = W6[3 * C + b] - (dMx + sax) if dob else W6[3 * C + b]
        W6[4 * C + b] = W6[4 * C + b] - (dMy + say) if dob else W6[4 * C + b]
        W6[5 * C + b] = W6[5 * C + b] - (dMz + saz) if dob else W6[5 * C + b]
        keep = run & dob
        S[18 * C + b] = dWx if keep else S[18 * C + b]
        S[19 * C + b] = dWy if keep else S[19 * C + b]
        S[20 * C + b] = dWz if keep else S[20 * C + b]
        S[21 * C + b] = dMx if keep else S[21 * C + b]
        S[22 * C + b] = dMy if keep else S[22 * C + b]
        S[23 * C + b] = dMz if keep else S[23 * C + b]
        S[24 * C + b] = wx if keep else S[24 * C + b]
        S[25 * C + b] = wy if keep else S[25 * C + b]
        S[26 * C + b] = wz if keep else S[26 * C + b]
        S[27 * C + b] = Mrx if keep else S[27 * C + b]
        S[28 * C + b] = Mry if keep else S[28 * C + b]
        S[29 * C + b] = Mrz if keep else S[29 * C + b]
        S[30 * C + b] = m1x if upd else S[30 * C + b]
        S[31 * C + b] = m1y if upd else S[31 * C + b]
        S[32 * C + b] = m1z if upd else S[32 * C + b]
        S[33 * C + b] = sax if keep else S[33 * C + b]
        S[34 * C + b] = say if keep else S[34 * C + b]
        S[35 * C + b] = saz if keep else S[35 * C + b]

    if mass_plug != 0:
        # the moving parts' feed-forward (the limits' scratch free until the allocation): the body rate it sees
        for b in range(C):
            SW[b] = Y[7 * C + b] if sensors else Z[10 * C + b]
            SW[C + b] = Y[8 * C + b] if sensors else Z[11 * C + b]
            SW[2 * C + b] = Y[9 * C + b] if sensors else Z[12 * C + b]
        _plug(mass_plug, -NA, Z, P, U, Z, W6, SW)                    # moving_mass (the controller's)
    if method == PAPER:
        for j in range(6 * C):
            CW[6 + 5 * N + j] = W6[j]
        return      # paper_update allocates (it cannot run without reference counting)
    _via_allocate_chunk(alloc, tag, Z, P, U, status, CW, W6, FAST, SAT)


@nb.njit(**_OPT)
def faults_update(tag, Z, P, U, status, CW, Q):
    """The allocation from the present state (``_present``) of every running vehicle with a rotor
    out and ``V_FPRES`` set, from the wrench ``control_update`` left in ``CW`` (its per-vehicle
    allocation skipped them), the world's up from the attitude in ``Q`` (the measurement, or the
    state without sensors), then the E block again (a plug-in: off the first flight's compile)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    w6, am, bm = CW[0:6], CW[6:6 + N], CW[6 + N:6 + 2 * N]
    oa, ob, oT = CW[6 + 2 * N:6 + 3 * N], CW[6 + 3 * N:6 + 4 * N], CW[6 + 4 * N:6 + 5 * N]
    W6 = CW[6 + 5 * N:6 + 5 * N + 6 * C]
    SW = CW[6 + 5 * N + 6 * C:6 + 5 * N + 6 * C + sw_fields(N)]
    done = False
    for b in range(C):
        if status[b] != RUNNING or P[V_FPRES * C + b] < 0.5:
            continue
        out = False
        for i in range(NA):
            out = out or P[(NV + R_WCOL * N) * C + i * C + b] == 0.0
        if not out:
            continue
        _gather(N, NA, C, b, Z, W6, w6, am, bm)
        for j in range(3):      # the actuators' shortfall compares against it from the next update on
            P[(V_FMD + j) * C + b] = w6[3 + j]
        P[V_FMDON * C + b] = 1.0
        _, _, _, _, _, _, R20, R21, R22 = _rot(Q[3 * C + b], Q[4 * C + b], Q[5 * C + b], Q[6 * C + b])
        _present(P, N, NA, C, b, Z, w6, am, bm, oa, ob, oT, SW, R20, R21, R22)
        _hold(N, NA, C, b, P, U, oa, ob, oT)
        done = True
    if done:
        esc(tag, Z, P, U)


@nb.njit(forceinline=True, **_LEAF)
def _gather(N, NA, C, b, Z, W6, w6, am, bm):
    """Vehicle ``b``'s desired wrench and servo angles out of the chunk, for a per-vehicle allocator."""
    for j in range(6):
        w6[j] = W6[j * C + b]
    for i in range(NA):
        am[i] = Z[(13) * C + i * C + b]
        bm[i] = Z[(13 + 2 * N) * C + i * C + b]


@nb.njit(forceinline=True, **_LEAF)
def _hold(N, NA, C, b, P, U, oa, ob, oT):
    """Vehicle ``b``'s allocation into the held commands (speeds from the thrusts)."""
    for i in range(NA):
        kk = P[(NV + R_K * N) * C + i * C + b]
        T = oT[i]
        omega = (1.0 if T > 0 else (-1.0 if T < 0 else 0.0)) * math.sqrt(abs(T) / kk)
        U[i * C + b] = oa[i]
        U[(N) * C + i * C + b] = ob[i]
        U[(2 * N) * C + i * C + b] = omega


@nb.njit(**_OPT)
def paper_update(tag, Z, P, U, status, CW):
    """The paper allocation of every running vehicle from the wrench ``control_update`` left in
    ``CW``, then the E block."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    # CW: as ``control_update``'s, the chunk's wrenches after the vehicle's scratch
    W6, w6, am, bm = CW[6 + 5 * N:6 + 5 * N + 6 * C], CW[0:6], CW[6:6 + N], CW[6 + N:6 + 2 * N]
    oa, ob, oT = CW[6 + 2 * N:6 + 3 * N], CW[6 + 3 * N:6 + 4 * N], CW[6 + 4 * N:6 + 5 * N]
    SW = CW[6 + 5 * N + 6 * C:6 + 5 * N + 6 * C + sw_fields(N)]
    for b in range(C):
        if status[b] != RUNNING:
            continue
        _gather(N, NA, C, b, Z, W6, w6, am, bm)
        allocate_paper(P, N, NA, C, b, w6, am, bm, oa, ob, oT, SW)
        _hold(N, NA, C, b, P, U, oa, ob, oT)
    esc(tag, Z, P, U)


@nb.njit(**_LEAF)
def esc(tag, Z, P, U):
    """The E block (twin of ``plant.esc.speed_to_voltage``): ``U`` voltage from ``U`` omega_ref and the motor speed;
    run once per control update, after the commands are held, so ideal joints and motors take them here
    (``servo_project`` and ``motor_project`` of an ideal part: the command from its step on)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    # the loop across a chunk computes both sides of a branch: with the Coulomb term in it, every
    # lane's tanh is called (32 calls a chunk's update) whether its motor has the term or not
    coulomb = False
    for j in range(NA * C):
        coulomb |= P[(NV + M_TC * N) * C + j] != 0.0
    if coulomb:
        for i in range(NA):
            for b in range(C):
                _esc(i, b, C, N, Z, P, U, True)
    else:
        for i in range(NA):
            for b in range(C):
                _esc(i, b, C, N, Z, P, U, False)


@nb.njit(forceinline=True, **_LEAF)
def _esc(i, b, C, N, Z, P, U, coulomb):
    """``esc`` for rotor ``i`` of vehicle ``b``; ``coulomb`` (a constant): some motor of the
    chunk has Coulomb friction."""
    Zi, Pi, Ui = _at(Z, i * C), _at(P, i * C), _at(U, i * C)  # views at the rotor's slot (``_rotor``)
    def p(f):
        return Pi[(NV + f * N) * C + b]
    wr = _clip(Ui[(2 * N) * C + b], p(M_WMIN), p(M_WMAX))
    fric = p(M_CV) * wr
    if coulomb and p(M_TC) != 0.0:
        fric = p(M_TC) * math.tanh(wr / p(M_WS)) + fric
    vss = p(M_KE) * wr + p(M_R) * (fric + p(R_B) * wr * abs(wr)) / p(M_KT)
    v = vss + p(M_KP) * (wr - Zi[(13 + 4 * N) * C + b])
    v = min(max(v, p(M_VMIN)), p(M_VS))
    _st(U, i * C + (3 * N) * C + b, v if p(M_KIND) == 1.0 else 0.0)
    for s in range(2):      # selects, not branches: the loop across a chunk stays vectorised
        base = R_SA if s == 0 else R_SB
        ideal = p(base) == 0.0
        j = (13 + 2 * s * N) * C + b
        _st(Z, i * C + j, _clip(Ui[(s * N) * C + b], p(base + 5), p(base + 6)) if ideal else Zi[j])
        _st(Z, i * C + j + N * C, 0.0 if ideal else Zi[j + N * C])
    ideal = p(M_KIND) == 0.0
    _st(Z, i * C + (13 + 4 * N) * C + b, wr if ideal else Zi[(13 + 4 * N) * C + b])
    _st(Z, i * C + (13 + 5 * N) * C + b, 0.0 if ideal else Zi[(13 + 5 * N) * C + b])


# ---- sensors and wind ------------------------------------------------------------------
@nb.njit(forceinline=True, **_LEAF)
def _every(k, m):
    """``(k // m, k % m)``, without the division (tens of cycles) when ``m`` is 1."""
    if m == 1:
        return k, 0
    return k // m, k % m


@nb.njit(**_LEAF)
def sense(tag, k, Z, P, Y, BIAS, RING, KEY, D, pose_every, imu_every, pose_dt):
    """Pose ring, pose sample and gyro at step ``k`` (twins of ``pose_measure`` and the gyro of
    ``imu_measure``; the accelerometer and the bias step follow the first RK4 stage)."""
    C = len(tag[0])
    slot = k % (D + 1)
    for f in range(7):
        for b in range(C):
            RING[(slot * 7 + f) * C + b] = Z[f * C + b]
    if k % pose_every == 0:
        j = k // pose_every
        src = (k - D) % (D + 1) if k >= D else (k + 1) % (D + 1)
        o = 0
        if C == 1:
            # one vehicle draws the pairs of 8 pose samples at once (as the IMU's below)
            jb = j >> 3
            if BIAS[BIAS_POSE_AT] != jb:
                key = KEY[1]
                for t in range(24):
                    BIAS[BIAS_POSE + t], BIAS[BIAS_POSE + 24 + t] = normal_pair(key, 24 * jb + t)
                BIAS[BIAS_POSE_AT] = jb
            o = BIAS_POSE + 3 * (j - 8 * jb)
        # branch-free with the own sincos: the loop vectorises across a chunk
        for b in range(C):
            if C == 1:
                n0, n1 = BIAS[o], BIAS[o + 24]
                n2, n3 = BIAS[o + 1], BIAS[o + 25]
                n4, n5 = BIAS[o + 2], BIAS[o + 26]
            else:
                key = KEY[C + b]
                n0, n1 = normal_pair(key, 3 * j)
                n2, n3 = normal_pair(key, 3 * j + 1)
                n4, n5 = normal_pair(key, 3 * j + 2)
            sp, sq = P[V_SIGP * C + b], P[V_SIGQ * C + b]
            for f in range(3):
                pm = RING[(src * 7 + f) * C + b] + sp * (n0 if f == 0 else (n1 if f == 1 else n2))
                Y[(13 + f) * C + b] = 0.0 if j == 0 else (pm - Y[(16 + f) * C + b]) / pose_dt
                Y[(16 + f) * C + b] = pm
                Y[f * C + b] = pm
            r0, r1, r2 = sq * n3, sq * n4, sq * n5
            th = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
            sh, ch = sincos(0.5 * th)
            s = 0.5 if th == 0.0 else sh / th
            qx2, qy2, qz2, qw2 = s * r0, s * r1, s * r2, ch
            px, py, pz, pw = (RING[(src * 7 + 3) * C + b], RING[(src * 7 + 4) * C + b],
                              RING[(src * 7 + 5) * C + b], RING[(src * 7 + 6) * C + b])
            Y[3 * C + b] = pw * qx2 + px * qw2 + py * qz2 - pz * qy2
            Y[4 * C + b] = pw * qy2 - px * qz2 + py * qw2 + pz * qx2
            Y[5 * C + b] = pw * qz2 + px * qy2 - py * qx2 + pz * qw2
            Y[6 * C + b] = pw * qw2 - px * qx2 - py * qy2 - pz * qz2
    j, r = _every(k, imu_every)
    if r == 0:
        # the sample's 12 normals into BIAS 6..17 in one loop: it vectorises across the draws
        # for one vehicle and across vehicles for a chunk
        if C == 1:
            # one vehicle draws the pairs of 8 samples at once into BIAS 34..129 (BIAS_IMU_AT: the
            # block drawn): a loop of 48 pairs vectorises and overlaps, where the 6 pairs of one
            # sample are one vector's latency; the key in a local, as KEY may alias BIAS for LLVM
            jb = j >> 3
            if BIAS[BIAS_IMU_AT] != jb:
                key = KEY[0]
                for t in range(48):
                    BIAS[BIAS_IMU + t], BIAS[BIAS_IMU + 48 + t] = normal_pair(key, 3 + 48 * jb + t)
                BIAS[BIAS_IMU_AT] = jb
            o = BIAS_IMU + 6 * (j - 8 * jb)
            for s in range(6):
                BIAS[6 + 2 * s] = BIAS[o + s]
                BIAS[7 + 2 * s] = BIAS[o + 48 + s]
        else:
            for s in range(6):
                for b in range(C):
                    BIAS[(6 + 2 * s) * C + b], BIAS[(7 + 2 * s) * C + b] = normal_pair(KEY[b], 3 + 6 * j + s)
        for f in range(3):
            for b in range(C):
                Y[(7 + f) * C + b] = Z[(10 + f) * C + b] + BIAS[f * C + b] + P[V_NG * C + b] * BIAS[(6 + f) * C + b]


@nb.njit(**_LEAF)
def sense_after(tag, k, Z, P, K1, Y, BIAS, KEY, imu_every):
    """Accelerometer (specific force from the first stage ``K1``) and the bias step (``imu_measure``)."""
    C = len(tag[0])
    j, r = _every(k, imu_every)
    if r != 0:
        return
    for b in range(C):
        qx, qy, qz, qw = Z[3 * C + b], Z[4 * C + b], Z[5 * C + b], Z[6 * C + b]
        vx, vy, vz = Z[7 * C + b], Z[8 * C + b], Z[9 * C + b]
        wx, wy, wz = Z[10 * C + b], Z[11 * C + b], Z[12 * C + b]
        g = P[V_G * C + b]
        fB0 = K1[7 * C + b] + (wy * vz - wz * vy) + g * (2 * (qx * qz - qy * qw))
        fB1 = K1[8 * C + b] + (wz * vx - wx * vz) + g * (2 * (qy * qz + qx * qw))
        fB2 = K1[9 * C + b] + (wx * vy - wy * vx) + g * (1 - 2 * (qx * qx + qy * qy))
        Y[10 * C + b], Y[11 * C + b], Y[12 * C + b] = fB0, fB1, fB2
    # Y accel holds the specific force until here; the normals were drawn by ``sense`` (BIAS 6..17)
    for f in range(3):
        for b in range(C):
            Y[(10 + f) * C + b] = Y[(10 + f) * C + b] + BIAS[(3 + f) * C + b] + P[V_NA * C + b] * BIAS[(9 + f) * C + b]
            BIAS[f * C + b] = P[V_PHIG * C + b] * BIAS[f * C + b] + P[V_SG * C + b] * BIAS[(12 + f) * C + b]
            BIAS[(3 + f) * C + b] = P[V_PHIA * C + b] * BIAS[(3 + f) * C + b] + P[V_SA * C + b] * BIAS[(15 + f) * C + b]


@nb.njit(**_LEAF)
def true_measurement(tag, Z, K1, P, Y):
    """With sensors off the measurement is the true state (p, q, omega, specific force, v_W)."""
    C = len(tag[0])
    for b in range(C):
        qx, qy, qz, qw = Z[3 * C + b], Z[4 * C + b], Z[5 * C + b], Z[6 * C + b]
        vx, vy, vz = Z[7 * C + b], Z[8 * C + b], Z[9 * C + b]
        wx, wy, wz = Z[10 * C + b], Z[11 * C + b], Z[12 * C + b]
        for f in range(7):
            Y[f * C + b] = Z[f * C + b]
        Y[7 * C + b], Y[8 * C + b], Y[9 * C + b] = wx, wy, wz
        g = P[V_G * C + b]
        Y[10 * C + b] = K1[7 * C + b] + (wy * vz - wz * vy) + g * (2 * (qx * qz - qy * qw))
        Y[11 * C + b] = K1[8 * C + b] + (wz * vx - wx * vz) + g * (2 * (qy * qz + qx * qw))
        Y[12 * C + b] = K1[9 * C + b] + (wx * vy - wy * vx) + g * (1 - 2 * (qx * qx + qy * qy))
        Y[13 * C + b] = (1 - 2 * (qy * qy + qz * qz)) * vx + 2 * (qx * qy - qz * qw) * vy + 2 * (qx * qz + qy * qw) * vz
        Y[14 * C + b] = 2 * (qx * qy + qz * qw) * vx + (1 - 2 * (qx * qx + qz * qz)) * vy + 2 * (qy * qz - qx * qw) * vz
        Y[15 * C + b] = 2 * (qx * qz - qy * qw) * vx + 2 * (qy * qz + qx * qw) * vy + (1 - 2 * (qx * qx + qy * qy)) * vz


@nb.njit(**_LEAF)
def wind_set(tag, P, U, XW, t):
    """``U`` wind = ``r mean_W + R_WA C x`` at time ``t`` (s), ``r = min(t / ramp_time, 1)`` (1
    without a ramp) (twin of ``plant.wind.wind_velocity_W``)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    for r in range(3):
        for b in range(C):
            s = 0.0
            for j in range(5):
                s += P[(V_RC + 5 * r + j) * C + b] * XW[j * C + b]
            ramp = P[V_WRAMP * C + b]
            f = 1.0 if ramp <= 0.0 else min(t / ramp, 1.0)
            U[(4 * N + r) * C + b] = f * P[(V_WMEAN + r) * C + b] + s


@nb.njit(**_LEAF)
def wind_advance(tag, k, P, XW, KEY, WS):
    """``x <- Phi x + Gamma n`` with normals ``5 (k + 1) ..`` (twin of ``plant.wind.wind_step``);
    ``WS`` (10) is scratch."""
    C = len(tag[0])
    n = WS[0:5]
    x = WS[5:10]
    for b in range(C):
        for j in range(5):
            n[j] = normal(KEY[2 * C + b], 5 * (k + 1) + j)
            x[j] = XW[j * C + b]
        for r in range(5):
            s = 0.0
            t = 0.0
            for j in range(5):
                s += P[(V_PHI + 5 * r + j) * C + b] * x[j]
                t += P[(V_GAM + 5 * r + j) * C + b] * n[j]
            XW[r * C + b] = s + t


# ---- the loop ------------------------------------------------------------------------
# ---- faults (plant.faults): a vehicle's events, each taking effect at its step --------------
FAULT_COAST, FAULT_BRAKE, FAULT_STUCK_ALPHA, FAULT_STUCK_BETA, FAULT_TOLD = 1, 2, 3, 4, 5
OPEN_R = 1e300      # ohm: the resistance of an open bridge, so the recorded current (V - K_e w) / R is 0


@nb.njit(forceinline=True, **_LEAF)
def _out_gains(P, C, b):
    """Vehicle ``b``'s attitude PIDs from here on: the gains for a rotor out (``V_FKP`` ...), and
    the actuators' shortfall's coefficient for a rotor out (``V_FDOBA``, where it has one)."""
    if P[V_FDOBA * C + b] < 1.0:
        P[V_DOBA * C + b] = P[V_FDOBA * C + b]
    for j in range(3):
        P[(V_KP + 3 + j) * C + b] = P[(V_FKP + j) * C + b]
        P[(V_KI + 3 + j) * C + b] = P[(V_FKI + j) * C + b]
        P[(V_KD + 3 + j) * C + b] = P[(V_FKD + j) * C + b]
        P[(V_IMAX + 3 + j) * C + b] = P[(V_FIMAX + j) * C + b]


@nb.njit(**_LEAF)
def apply_faults(tag, k, Z, P, EV):
    """The faults of step ``k``: ``EV`` (events, 3 C) holds per event and vehicle its step, rotor and
    kind (``FAULT_*``; step -1: none).  A fault changes the rotor's parameters from then on:
    coasting (the ESC off: no current, whatever the back-EMF, and 0 V), braking (0 V across the
    windings), a servo stuck at its angle (travel and rate 0 from there), or the allocator told the
    rotor is off (its weight column 0: ``limits`` takes it out)."""
    C = len(tag[0])
    N = len(tag[1])
    kf = float(k)
    for j in range(EV.shape[0]):
        for b in range(C):
            if EV[j, b] != kf:
                continue
            i = int(EV[j, C + b])
            kind = int(EV[j, 2 * C + b])
            o = NV * C + i * C + b      # field f of the rotor at o + f N C
            if kind == FAULT_COAST:
                P[o + M_INVR * N * C] = 0.0
                P[o + M_INVL * N * C] = 0.0
                P[o + M_R * N * C] = OPEN_R
                Z[(13 + 5 * N) * C + i * C + b] = 0.0
            if kind == FAULT_COAST or kind == FAULT_BRAKE:
                P[o + M_VS * N * C] = 0.0
                P[o + M_VMIN * N * C] = 0.0
                P[o + M_WMAX * N * C] = 0.0      # a speed lag's (and an ideal motor's) reference: 0
                P[o + M_WMIN * N * C] = 0.0
            if kind == FAULT_STUCK_ALPHA or kind == FAULT_STUCK_BETA:
                s = 0 if kind == FAULT_STUCK_ALPHA else 1
                base = R_SA if s == 0 else R_SB
                th = Z[(13 + 2 * s * N) * C + i * C + b]
                P[o + (base + 4) * N * C] = 0.0
                P[o + (base + 5) * N * C] = th
                P[o + (base + 6) * N * C] = th
                Z[(13 + (2 * s + 1) * N) * C + i * C + b] = 0.0
            if kind == FAULT_TOLD:
                P[o + R_WCOL * N * C] = 0.0
                _out_gains(P, C, b)


@nb.njit(**_LEAF)
def detect_faults(tag, Z, P, U, status):
    """The failed-rotor detector (``control.config.FaultConfig``), at a control update before the
    controller: while no rotor of a vehicle is out, the rotor whose measured speed is farthest below
    the speed held since the last update, if by more than ``V_FDET``, is out from here on (as told:
    its weight column 0, the attitude gains for a rotor out)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    for b in range(C):
        thr = P[V_FDET * C + b]
        if thr > 0.0 and status[b] == RUNNING:
            worst = -1
            gap = thr
            for i in range(NA):
                if P[(NV + R_WCOL * N) * C + i * C + b] == 0.0:
                    worst = -2
                    break
                d = U[(2 * N) * C + i * C + b] - Z[(13 + 4 * N) * C + i * C + b]
                if d > gap:
                    worst, gap = i, d
            if worst >= 0:
                P[(NV + R_WCOL * N) * C + worst * C + b] = 0.0
                _out_gains(P, C, b)


@nb.njit(**_LEAF)
def _check_exit(tag, Z, X0, status, t_exit, t, limits):
    """Mark vehicles that left the envelope; ``limits`` = (ground_z, bound, max_speed, max_rate)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    ground, bound, vmax, wmax = limits[0], limits[1], limits[2], limits[3]
    # first branch-free passes (they vectorise): is any field of the chunk not finite, is any
    # running vehicle outside?  (A loop over a vehicle's fields inside the loop across vehicles
    # kept that one scalar; a vehicle that stopped not finite sends the chunk to the exact pass.)
    nf = 0
    for j in range(13 * C):
        nf += 0 if abs(Z[j]) < math.inf else 1
    for r in range(6):
        for j in range(NA * C):
            nf += 0 if abs(Z[(13 + r * N) * C + j]) < math.inf else 1
    bad = 0
    alive = 0
    for b in range(C):
        dist = max(abs(Z[b] - X0[b]), abs(Z[C + b] - X0[C + b]), abs(Z[2 * C + b] - X0[2 * C + b]))
        v2 = Z[7 * C + b] ** 2 + Z[8 * C + b] ** 2 + Z[9 * C + b] ** 2
        w2 = Z[10 * C + b] ** 2 + Z[11 * C + b] ** 2 + Z[12 * C + b] ** 2
        out = (v2 > vmax * vmax) | (w2 > wmax * wmax) | (Z[2 * C + b] < ground) | (dist > bound)
        running = status[b] == RUNNING
        bad += 1 if (out and running) else 0
        alive += 1 if running else 0
    if bad == 0 and nf == 0:
        return alive
    alive = 0
    for b in range(C):
        if status[b] != RUNNING:
            continue
        finite = True
        for r in range(13):
            if not math.isfinite(Z[r * C + b]):
                finite = False
        for r in range(6):
            for i in range(NA):
                if not math.isfinite(Z[(13 + r * N) * C + i * C + b]):
                    finite = False
        dist = 0.0
        for r in range(3):
            dist = max(dist, abs(Z[r * C + b] - X0[r * C + b]))
        v2 = Z[7 * C + b] ** 2 + Z[8 * C + b] ** 2 + Z[9 * C + b] ** 2
        w2 = Z[10 * C + b] ** 2 + Z[11 * C + b] ** 2 + Z[12 * C + b] ** 2
        code = RUNNING
        if not finite:
            code = NON_FINITE
        elif v2 > vmax * vmax or w2 > wmax * wmax:
            code = DIVERGED
        elif Z[2 * C + b] < ground:
            code = HIT_GROUND
        elif dist > bound:
            code = LEFT_BOUNDS
        if code != RUNNING:
            status[b] = code
            t_exit[b] = t
        else:
            alive += 1
    return alive


_via_chunk_mode = _by_address(chunk_mode)
_via_apply_faults = _by_address(apply_faults)
_via_wind_set = _by_address(wind_set)
_via_sense = _by_address(sense)
_via_estimate = _by_address(estimate)
_via_detect_faults = _by_address(detect_faults)
_via_control_update = _by_address(control_update)
_via_derivative = _by_address(derivative)
_via_sense_after = _by_address(sense_after)
_via_true_measurement = _by_address(true_measurement)
_via_rk4_step = _by_address(rk4_step)
_via_wind_advance = _by_address(wind_advance)
_via_check_exit = _by_address(_check_exit)


@nb.njit(**_OPT)
def run_chunk(tag, Z, P, U, S, Y, BIAS, XW, RING, KEY, REFT, ref_idx, k0, k1, n_steps, presensed, ctl_on, opt,
              dt, pose_dt, LZ, LU, LY, LR, LW, X0, status, t_exit, limits, TAB, EV):
    """Steps ``k0 <= k < k1`` of one chunk (``t = k dt``), and the observation at ``k1`` when it
    is ``n_steps``; returns the number still running.  ``opt`` (int64): ctl_every, imu_every,
    pose_every, D, log_every, sensors, wind_on, gyroscopic, method, servo_reaction, moving_mass,
    the paper allocator's plug-in (``PLUG_PAPER``), the present-state allocation's (``PLUG_FAULTS``); ``TAB`` the aerodynamic tables
    (``table_lookup``) after the plug-ins' addresses (``TAB[0]`` the tables', ``TAB[1]`` the moving
    mass distribution's).  Each step: wind, sensors
    (unless ``presensed`` at ``k0``), controller (``ctl_on``), first stage, accelerometer,
    log (row ``k // log_every`` of each vehicle's ``LZ, LU, LY, LR, LW``, ``(C, rows, fields)``
    each), RK4 rest, wind step, envelope; before all of it the step's faults (``EV``, ``apply_faults``).
    The kernels it calls are compiled without reference counting; the reference row is read
    in place (a view taken per step would count references every step)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    n = (13 + 6 * N) * C
    # zeros: the padding rotors' fields (NA <= i < N) are never written and stay 0 through RK4
    ZS = np.zeros(n)
    ZB = np.zeros(n)
    K1 = np.zeros(n)
    K2 = np.zeros(n)
    K3 = np.zeros(n)
    K4 = np.zeros(n)
    WR = np.zeros(NWR * C)
    FR = np.zeros(fr_fields(N, C))
    FW = np.zeros(fw_fields(N, C))
    CW = np.empty(cw_fields(N, C))
    W6, DA, FAST, SAT = np.empty(6 * C), np.empty(6 * C), np.empty(C), np.empty(N * C)
    TQ = np.zeros(6 * C)    # the rotors' torques: 0 unless the plug-in fills them
    WS = np.empty(10)
    ctl_every, imu_every, pose_every, D, log_every = opt[0], opt[1], opt[2], opt[3], opt[4]
    sensors, wind_on, gyro_on, method = opt[5] != 0, opt[6] != 0, opt[7] != 0, opt[8]
    react_on = opt[9] != 0
    mode = _via_chunk_mode(opt[L_CHUNK_MODE], tag, P, gyro_on, react_on, dt)
    mass_ff = 0
    if opt[10] != 0:     # moving_mass: the parts' terms replace the servo reaction
        mode = (mode | MODE_MASS) & ~MODE_REACT
        for b in range(C):
            mass_ff = int(TAB[1]) if P[V_PFF * C + b] > 0.5 else mass_ff
    alive = C
    kend = k1 + 1 if k1 == n_steps else k1
    faults = EV.shape[0] > 0
    detect = False      # a vehicle with the failed-rotor detector on
    for b in range(C):
        detect = detect or P[V_FDET * C + b] > 0.0
    for k in range(k0, kend):
        ref_row = ref_idx[k]
        if faults:
            _via_apply_faults(opt[L_APPLY_FAULTS], tag, k, Z, P, EV)
        if wind_on:
            _via_wind_set(opt[L_WIND_SET], tag, P, U, XW, k * dt)
        if sensors and not (presensed and k == k0):
            _via_sense(opt[L_SENSE], tag, k, Z, P, Y, BIAS, RING, KEY, D, pose_every, imu_every, pose_dt)
            _via_estimate(opt[L_ESTIMATE], tag, k, P, Y, D, pose_every, dt, BIAS)
        if ctl_on and (ctl_every == 1 or k % ctl_every == 0):
            if detect:
                _via_detect_faults(opt[L_DETECT_FAULTS], tag, Z, P, U, status)
            _plug(int(TAB[3]), NA, Z, P, U, TQ, TQ, TQ)                 # rotor_torques
            _via_control_update(opt[L_CONTROL_UPDATE], tag, k, Z, P, REFT, ref_row, S, Y, U, dt * ctl_every, sensors,
                                                        method, status, CW, W6, DA, FAST, SAT, TQ, mass_ff,
                                                        opt[L_ALLOCATE_CHUNK])
            if method == PAPER:
                _plug(opt[PLUG_PAPER], NA, Z, P, U, status, CW, CW)     # paper_update
            elif opt[PLUG_FAULTS] != 0:
                _plug(opt[PLUG_FAULTS], NA, Z, P, U, status, CW, Y if sensors else Z)     # faults_update
        _via_derivative(opt[L_DERIVATIVE], tag, Z, P, U, K1, WR, FR, FW, mode, TAB)
        if sensors:
            _via_sense_after(opt[L_SENSE_AFTER], tag, k, Z, P, K1, Y, BIAS, KEY, imu_every)
        else:
            _via_true_measurement(opt[L_TRUE_MEASUREMENT], tag, Z, K1, P, Y)
        row, phase = _every(k, log_every)
        if phase == 0:
            # vehicle-major rows: the result is the logs reshaped, without a transposing copy
            for b in range(C):
                for f in range(13):
                    LZ[b, row, f] = Z[f * C + b]
                for f in range(6):
                    for i in range(NA):
                        LZ[b, row, 13 + f * NA + i] = Z[(13 + f * N) * C + i * C + b]
                for f in range(4):
                    for i in range(NA):
                        LU[b, row, f * NA + i] = U[(f * N) * C + i * C + b]
                for f in range(NMEAS):
                    LY[b, row, f] = Y[f * C + b]
                for f in range(NREF):
                    LR[b, row, f] = REFT[ref_row, f * C + b]
                for f in range(NWR):
                    LW[b, row, f] = WR[f * C + b]
        if k == n_steps:
            break
        _via_rk4_step(opt[L_RK4_STEP], tag, Z, P, U, dt, ZS, ZB, K1, K2, K3, K4, WR, FR, FW, mode, TAB)
        if wind_on:
            _via_wind_advance(opt[L_WIND_ADVANCE], tag, k, P, XW, KEY, WS)
        alive = _via_check_exit(opt[L_CHECK_EXIT], tag, Z, X0, status, t_exit, (k + 1) * dt, limits)
        if alive == 0:
            break
    return alive


@nb.njit(nogil=True, **_OPT)
def run_serial(tag, Z, P, U, S, Y, BIAS, XW, RING, KEY, REFT, ref_idx, k0, k1, n_steps, presensed, ctl_on, opt,
               dt, pose_dt, LZ, LU, LY, LR, LW, X0, status, t_exit, limits, TAB, EV):
    """``run_chunk`` over every chunk (leading axis) in turn; returns the number still running.

    Releases the GIL, so threads over disjoint ranges of chunks run it in parallel
    (``engine.simulate`` does; ``prange`` cannot pass the compile-time ``tag``).
    """
    alive = 0
    for c in range(Z.shape[0]):
        if k0 > 0 or k1 < n_steps:
            running = 0
            for b in range(status.shape[1]):
                if status[c, b] == RUNNING:
                    running += 1
            if running == 0:
                continue
        alive += run_chunk(tag, Z[c], P[c], U[c], S[c], Y[c], BIAS[c], XW[c], RING[c], KEY[c], REFT[c], ref_idx,
                           k0, k1, n_steps, presensed, ctl_on, opt, dt, pose_dt, LZ[c], LU[c], LY[c], LR[c], LW[c],
                           X0[c], status[c], t_exit[c], limits, TAB, EV[c])
    return alive


@nb.njit(nogil=True, **_OPT)
def sense_serial(tag, k, Z, P, Y, BIAS, RING, KEY, D, pose_every, imu_every, pose_dt):
    """``sense`` and ``estimate`` for every chunk at step ``k`` (the Python-controller path)."""
    for c in range(Z.shape[0]):
        sense(tag, k, Z[c], P[c], Y[c], BIAS[c], RING[c], KEY[c], D, pose_every, imu_every, pose_dt)
        estimate(tag, k, P[c], Y[c], D, pose_every, pose_dt / pose_every, BIAS[c])


@nb.njit(nogil=True, **_OPT)
def esc_serial(tag, Z, P, U):
    """``esc`` for every chunk."""
    for c in range(Z.shape[0]):
        esc(tag, Z[c], P[c], U[c])


# ---- the Python-controller path: one compiled call per control update ----------------------
@nb.njit(nogil=True, **_OPT)
def py_sense(tag, k, Z, P, Y, BIAS, RING, KEY, opt, pose_dt, y):
    """Sense (``sense_serial``) at step ``k`` with sensors on (``opt[5]``), then ``y`` (B, 13) =
    what a Python controller sees: ``p_W, q_WB``, ``v_B = R(q)^T v_W`` and gyro from ``Y``,
    or the true rigid-body state with sensors off."""
    C = len(tag[0])
    sensors = opt[5] != 0
    if sensors:
        sense_serial(tag, k, Z, P, Y, BIAS, RING, KEY, opt[3], opt[2], opt[1], pose_dt)
    B = y.shape[0]
    for c in range(Z.shape[0]):
        Zc, Yc = Z[c], Y[c]
        for b in range(min(C, B - c * C)):
            r = c * C + b
            if not sensors:
                for f in range(13):
                    y[r, f] = Zc[f * C + b]
                continue
            qx, qy, qz, qw = Yc[3 * C + b], Yc[4 * C + b], Yc[5 * C + b], Yc[6 * C + b]
            vx, vy, vz = Yc[13 * C + b], Yc[14 * C + b], Yc[15 * C + b]
            for f in range(7):
                y[r, f] = Yc[f * C + b]
            y[r, 7] = (1 - 2 * (qy * qy + qz * qz)) * vx + 2 * (qx * qy + qz * qw) * vy + 2 * (qx * qz - qy * qw) * vz
            y[r, 8] = 2 * (qx * qy - qz * qw) * vx + (1 - 2 * (qx * qx + qz * qz)) * vy + 2 * (qy * qz + qx * qw) * vz
            y[r, 9] = 2 * (qx * qz + qy * qw) * vx + 2 * (qy * qz - qx * qw) * vy + (1 - 2 * (qx * qx + qy * qy)) * vz
            for f in range(3):
                y[r, 10 + f] = Yc[(7 + f) * C + b]


@nb.njit(nogil=True, **_OPT)
def py_command(tag, u, Z, P, U):
    """Hold the commands ``u`` ((B, 3N), or (1, 3N) for every vehicle: alpha, beta, omega) in
    ``U`` (padding lanes take the last vehicle's), then the E block (``esc``)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    B = u.shape[0]
    for c in range(Z.shape[0]):
        for b in range(C):
            r = min(c * C + b, B - 1)
            for f in range(3):
                for i in range(NA):
                    U[c, (f * N) * C + i * C + b] = u[r, f * NA + i]
    esc_serial(tag, Z, P, U)


@nb.njit(nogil=True, **_OPT)
def py_cycle(tag, u, Z, P, U, S, Y, BIAS, XW, RING, KEY, REFT, ref_idx, k0, k1, n_steps, opt, dt, pose_dt,
             LZ, LU, LY, LR, LW, X0, status, t_exit, limits, TAB, EV, y):
    """One update of a Python controller on one thread: hold ``u`` (``py_command``), run steps
    ``k0 .. k1`` (``run_serial``, sensed at ``k0`` already), then sense at the next control step
    into ``y`` (``py_sense``) when it is within the run.  Returns the number still running."""
    py_command(tag, u, Z, P, U)
    alive = run_serial(tag, Z, P, U, S, Y, BIAS, XW, RING, KEY, REFT, ref_idx, k0, k1, n_steps, True, False, opt,
                       dt, pose_dt, LZ, LU, LY, LR, LW, X0, status, t_exit, limits, TAB, EV)
    if alive > 0 and k0 + opt[0] <= n_steps:
        py_sense(tag, k0 + opt[0], Z, P, Y, BIAS, RING, KEY, opt, pose_dt, y)
    return alive
