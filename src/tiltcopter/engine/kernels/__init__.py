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

The kernels are kept in one module per component: ``compiler`` (the Numba
pipeline, intrinsics, the leaves' calls by address), ``layout`` (the arrays' fields), ``mathlib``
(sine, cosine and arc tangent that vectorise), ``plant``, ``allocation``, ``estimator``,
``controller``, ``sensors``, ``wind``, ``faults`` and ``loop`` (``run_chunk``, ``run_serial``).
This package's namespace holds the names of all of them (``kernels.NV``, ``kernels.run_serial``).
"""

from . import (
    allocation,
    compiler,
    controller,
    estimator,
    faults,
    layout,
    loop,
    mathlib,
    plant,
    sensors,
    wind,
)

# every kernel, field and helper of the components, as one namespace (``kernels.NV``, ``kernels.run_serial``)
for _m in (compiler, layout, mathlib, plant, allocation, estimator, controller, sensors, wind, faults, loop):
    globals().update({_k: _v for _k, _v in vars(_m).items() if _k in _m.__all__})
del _m
