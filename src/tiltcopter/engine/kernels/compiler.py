"""The engine's Numba pipeline (function attributes, the SLP vectoriser, ``noalias``),
its intrinsics (array views and stores, fused multiply-adds, plug-in calls) and the leaves' calls by
address (``_by_address``)."""

from __future__ import annotations

import os

import llvmlite.binding as ll
import numba as nb
from llvmlite import ir
from numba.core import cgutils, types
from numba.core import config as nb_config
from numba.core.compiler import CompilerBase, DefaultPassBuilder
from numba.core.compiler_machinery import register_pass
from numba.core.lowering import Lower
from numba.core.typed_passes import NativeLowering
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

from ..random import _fma

__all__ = [
    "LEAVES",
    "L_ALLOCATE_CHUNK",
    "L_APPLY_FAULTS",
    "L_CHECK_EXIT",
    "L_CHUNK_MODE",
    "L_CONTROL_UPDATE",
    "L_DERIVATIVE",
    "L_DETECT_FAULTS",
    "L_ESTIMATE",
    "L_RK4_STEP",
    "L_SENSE",
    "L_SENSE_AFTER",
    "L_TRUE_MEASUREMENT",
    "L_WIND_ADVANCE",
    "L_WIND_SET",
    "OPT_LEAF",
    "PLUG_ARRAYS",
    "TYPED",
    "_COMPILING",
    "_LEAF",
    "_OPT",
    "_WIDE",
    "_Compiler",
    "_Lower",
    "_NativeLowering",
    "_NoAliasCompiler",
    "_at",
    "_by_address",
    "_chunk_width",
    "_fma",
    "_lanes",
    "_opaque",
    "_plug",
    "_st",
    "_wide",
]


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


# One vehicle's kernels that prefer 512-bit vectors all the same: ``sense`` draws 48 pairs of
# normals at once, a loop across draws (17 % faster at 8 wide; the controller's were twice as slow)
_WIDE_ONE = ("sense",)


class _Lower(Lower):
    """Numba's lowering, with the engine's function attributes: a chunk's kernels prefer 512-bit
    vectors (a vector of 8 vehicles); one vehicle's keep LLVM's choice (256 bits), with which its
    loops across a few rotors run 10 % faster (paired runs) than with 8-wide masked vectors, but
    for those of ``_WIDE_ONE``."""

    def pre_lower(self):
        super().pre_lower()
        if _wide() and _COMPILING and (_COMPILING[-1] > 1 or self.fndesc.qualname in _WIDE_ONE):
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
def _opaque(typingctx, x):
    """``x`` (an integer) as a value LLVM cannot see through (an empty inline ``asm``).  A loop
    across a chunk's ``C`` vehicles bounded by it is not unrolled in full, so the loop vectoriser
    takes it across the vehicles: unrolled, a loop inside its body got vectorised instead (six
    draws in eight lanes, their stores scattered)."""
    if not isinstance(x, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        v = context.cast(builder, args[0], signature.args[0], types.intp)
        ty = v.type
        return builder.asm(ir.FunctionType(ty, [ty]), "", "=r,0", [v], False)
    return types.intp(x), codegen


@nb.njit(forceinline=True, cache=True)
def _lanes(n, C):
    """``n`` (a multiple of the chunk width ``C``: a chunk's fields) as the bound of a loop across
    the chunk, through ``_opaque`` so that LLVM does not unroll it in full; for ``C = 8`` written
    ``_opaque(n >> 3) << 3``, still hidden but known a multiple of 8, so the 8-wide vector body
    needs no scalar remainder.  One vehicle's bound stays the plain ``n``."""
    if C == 1:
        return n
    return _opaque(n >> 3) << 3 if C % 8 == 0 else _opaque(n)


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


# an array's fields (Numba's data model: meminfo, parent, nitems, itemsize, data, shape, strides)
# that a leaf reads: it counts no references (meminfo), boxes nothing (parent), takes lengths
# from the shape (nitems is read by .size and whole-array functions, which leaves do not use),
# and indexes a C array from its shape (itemsize and strides only for other layouts); the
# whole suite passes with the others poisoned (tests/test_leaf_calls.py does it for a few flights)
_LEAF_READS = frozenset({4, 5})
_LEAF_READS_A = frozenset({4, 5, 6})
# for a test: $TILTCOPTER_LEAN_POISON (an integer) fills those fields instead, an address and sizes
# that would crash or change the numbers were a leaf to read them (tests/test_leaf_calls.py)
_POISON = os.environ.get("TILTCOPTER_LEAN_POISON")
LEAN_POISON = int(_POISON, 0) if _POISON else None


def _lean(builder, ty, val):
    """``val`` (of type ``ty``) as passed to a leaf: an array's fields that the leaf does not read
    undefined, so that the call stores only 2 of its 7 words of arguments (most of them on the
    stack: about 1 ns an array, of some 65 a chunk's step passes)."""
    if not isinstance(ty, types.Array):
        return val
    keep = _LEAF_READS if ty.layout == "C" else _LEAF_READS_A
    out = ir.Constant(val.type, ir.Undefined)
    for j, el in enumerate(val.type.elements):
        if j in keep:
            f = builder.extract_value(val, j)
        elif LEAN_POISON is None:
            continue
        elif isinstance(el, ir.PointerType):
            f = builder.inttoptr(ir.Constant(ir.IntType(64), LEAN_POISON), el)
        elif isinstance(el, ir.ArrayType):
            f = ir.Constant(el, [ir.Constant(el.element, LEAN_POISON)] * el.count)
        else:
            f = ir.Constant(el, LEAN_POISON)
        out = builder.insert_value(out, f, j)
    return out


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
            vals = [_lean(builder, t, context.cast(builder, v, a, t))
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
