"""Packing a heterogeneous batch into the kernels' chunked structure-of-arrays layout."""

from __future__ import annotations

import math
from functools import lru_cache, wraps
from operator import attrgetter

import numpy as np

from ..errors import InputError
from ..control.allocation import ExactAllocator, RotorGeometry
from ..control.config import AllocationMethod, EstimatorConfig
from ..control.pid import gain_arrays, out_gain_arrays
from ..plant.aero import CONFIG_AXES, LINEAR, TABLE, aero_params
from ..plant.motor import motor_params
from ..plant.sensors import ImuParams, bias_step
from ..plant.servo import servo_params
from . import kernels as k


def chunk_width(n_vehicles: int) -> int:
    """Vehicles per chunk: 1 (scalar code) for small batches, 8 (SIMD across vehicles, one
    AVX-512 vector) above.  Eight is the width at which a chunk's parameters stay in the L1
    cache through the derivative: the full loop costs 262 ns per vehicle-step at 8 against 309
    at 16 (one thread, 1,024 vehicles)."""
    return 1 if n_vehicles < 8 else 8


def rotor_slots(N: int) -> int:
    """Rotor slots of the kernels' layout for ``N`` arms: 8 (any vehicle of up to 8 arms), else
    the next multiple of 8.  A rotor block is laid out with this stride whatever the arm count,
    so that the distance between two fields is a compile-time constant (with a run-time one
    LLVM cannot prove the stores of a loop across vehicles independent, and leaves it scalar)."""
    return 8 if N <= 8 else -(-N // 8) * 8


def tag_of(C: int, N: int) -> tuple:
    """The kernels' shape tag ``((0,) * C, (0,) * rotor_slots(N), N)``: the chunk width ``C`` and
    the rotor slots compile-time constants (the lengths of tuples: one kernel set per chunk
    width, 1 or 8, for every vehicle of up to 8 arms), the arm count ``N`` a run-time integer."""
    return ((0,) * C, (0,) * rotor_slots(N), int(N))


def widen(a: np.ndarray, head: int, N: int) -> np.ndarray:
    """Rows ``(B, head + m N)`` (``head`` fields, then ``m`` blocks of ``N`` rotor fields) laid out
    with ``rotor_slots(N)`` slots a block, the padding zero: ``(B, head + m rotor_slots(N))``."""
    a = np.asarray(a)
    B, F = a.shape
    NM = rotor_slots(N)
    m = (F - head) // N if N else 0
    out = np.zeros((B, head + m * NM), dtype=a.dtype)
    out[:, :head] = a[:, :head]
    out[:, head:].reshape(B, m, NM)[:, :, :N] = a[:, head:head + m * N].reshape(B, m, N)
    return out


ALIGN = 64     # bytes: a cache line, and one 512-bit vector of a chunk's field (8 doubles)


def aligned_empty(shape, dtype=float) -> np.ndarray:
    """``np.empty(shape, dtype)`` starting at an ``ALIGN``-byte boundary.  NumPy's arrays start 16
    bytes into a line, so that every 512-bit load and store of a chunk's field (a row of ``C = 8``
    doubles) spanned two cache lines: a chunk's step is 11 % slower so (paired runs)."""
    dtype = np.dtype(dtype)
    shape = (int(shape),) if isinstance(shape, (int, np.integer)) else tuple(shape)
    n = math.prod(shape)      # (np.prod costs a one-vehicle set-up 3 us a call)
    buf = np.empty(n + ALIGN // dtype.itemsize, dtype=dtype)
    o = (-buf.ctypes.data % ALIGN) // dtype.itemsize
    return buf[o:o + n].reshape(shape)


def aligned_zeros(shape, dtype=float) -> np.ndarray:
    """``np.zeros(shape, dtype)`` from an ``ALIGN``-byte boundary (``aligned_empty``)."""
    out = aligned_empty(shape, dtype)
    out[...] = 0
    return out


def aligned(a: np.ndarray) -> np.ndarray:
    """``a`` itself where it is C-contiguous from an ``ALIGN``-byte boundary, else such a copy."""
    if a.flags.c_contiguous and a.ctypes.data % ALIGN == 0:
        return a
    out = aligned_empty(a.shape, a.dtype)
    out[...] = a
    return out


def to_chunks(a: np.ndarray, C: int, dtype=float, align: bool = False) -> np.ndarray:
    """``(B, F)`` per-vehicle rows to ``(n_chunks, F * C)`` field-major chunks (last vehicle padded),
    a new array (one transposing copy; with ``align`` from a cache line's start, for the kernels)."""
    a = np.asarray(a, dtype=dtype)
    B, F = a.shape
    out = (aligned_empty if align else np.empty)((-(-B // C), F, C), dtype=dtype)
    full = B // C
    out[:full] = a[:full * C].reshape(full, C, F).transpose(0, 2, 1)
    if full < out.shape[0]:
        out[full, :, :B - full * C] = a[full * C:].T
        out[full, :, B - full * C:] = a[-1][:, None]
    return out.reshape(out.shape[0], F * C)


def _geometry_key(vehicle, weights) -> bytes:
    A = vehicle.arrays
    parts = [A.R_BA, A.offset, A.L, A.l, A.alpha_tilt, A.beta_tilt, A.alpha_fixed, A.beta_fixed, A.k, A.b, A.spin,
             A.alpha_min, A.alpha_max, A.beta_min, A.beta_max, A.bidirectional, np.asarray(weights, dtype=float)]
    return b"".join(np.ascontiguousarray(p, dtype=float).tobytes() for p in parts)


_ALLOCATION_FIELDS: dict = {}     # geometry key -> rows: repeated runs of one vehicle solve once
# (id(vehicle), id(config), flags) -> (vehicle, config, row): repeated runs of the same objects
# (frozen, and kept here so that their ids stay theirs) pack once; the wind fields are set per run
_ROWS: dict = {}


def _allocation_fields(vehicle, config) -> np.ndarray:
    """Rotor rows of the allocator (``R_AK .. R_WCOL``), ``(NR, N)``; one solve per distinct
    geometry (kept across calls, the 256 latest)."""
    w = config.allocation.rotor_weights
    key = _geometry_key(vehicle, w if w is not None else np.ones(vehicle.n_arms))
    if key in _ALLOCATION_FIELDS:
        return _ALLOCATION_FIELDS[key]
    if len(_ALLOCATION_FIELDS) >= 256:
        _ALLOCATION_FIELDS.pop(next(iter(_ALLOCATION_FIELDS)))
    g = RotorGeometry(vehicle)
    if not g.lever_constant:
        raise InputError(f"vehicle {vehicle.name!r}: the compiled allocators need a constant lever (L along the arm "
                         "x axis, l along x or no joints); use a Python controller")
    alloc = ExactAllocator(vehicle, config.allocation)
    N = g.n
    idx = np.arange(N)
    X = alloc._solver(alloc._rest_lever, np.ones(N, dtype=bool), idx)  # z = X w
    rows = np.zeros((k.NR, N))
    j = 0
    for i in range(N):
        E = g.basis[i]
        n = E.shape[1]
        rows[k.R_Y:k.R_Y + 18, i] = (E @ X[j:j + n]).ravel()
        j += n
        rows[k.R_E:k.R_E + 3, i] = E[:, 0]
        if n > 1:
            rows[k.R_E + 3:k.R_E + 6, i] = E[:, 1]
        rows[k.R_PROJ:k.R_PROJ + 9, i] = (E @ E.T).ravel()
    rows[k.R_AK] = g.kind
    rows[k.R_ATILT], rows[k.R_BTILT] = g.alpha_tilt, g.beta_tilt
    rows[k.R_AFIX], rows[k.R_BFIX] = g.alpha_fixed, g.beta_fixed
    rows[k.R_AMIN], rows[k.R_AMAX], rows[k.R_BMIN], rows[k.R_BMAX] = g.alpha_min, g.alpha_max, g.beta_min, g.beta_max
    rows[k.R_BIDIR] = g.bidirectional
    rows[k.R_RHO:k.R_RHO + 3] = alloc._rest_lever.T
    rows[k.R_C] = g.c
    rows[k.R_WCOL] = alloc.rotor_weights ** -0.5
    rows[k.R_TMAX] = g.thrust_max
    _ALLOCATION_FIELDS[key] = (rows, 1.0 / g.l_ref)
    return _ALLOCATION_FIELDS[key]


def identity_cached(maxsize: int):
    """Cache a one-argument function on its argument's identity (the argument is kept, so its id
    stays its own; the oldest of ``maxsize`` goes first): a repeated run of the same objects
    skips hashing a model tree, which costs a one-vehicle set-up tens of microseconds."""
    def wrap(fn):
        store: dict = {}

        @wraps(fn)
        def cached(obj):
            hit = store.get(id(obj))
            if hit is not None and hit[0] is obj:
                return hit[1]
            if len(store) >= maxsize:
                store.pop(next(iter(store)))
            value = fn(obj)
            store[id(obj)] = (obj, value)
            return value
        return cached
    return wrap


@identity_cached(64)
@lru_cache(maxsize=64)
def arm_parts(arms) -> tuple:
    """``(servo alpha, servo beta, motor)`` params of a vehicle's arms, cached (by identity, then
    equality): a sweep over body parameters packs its arms once."""
    from types import SimpleNamespace
    v = SimpleNamespace(arms=arms)
    return servo_params(v, "alpha"), servo_params(v, "beta"), motor_params(v)


class TablePack:
    """The aerodynamic tables of a batch, one flat array for the kernels (layout at
    ``kernels.TAB_HEAD``); a table shared by vehicles (the same ``AeroTable``, as
    ``plant.aero.load_aero_table`` returns for one file name) is packed once."""

    def __init__(self):
        self._parts: list = [np.zeros(k.TAB_PLUGS)]     # the plug-ins' addresses (kernels.TAB_PLUGS)
        self._size = k.TAB_PLUGS
        self._at: dict = {}

    def offset(self, table) -> int:
        """Where ``table`` (a ``plant.aero.AeroTable``) starts in ``array()``; packs it on first sight."""
        if id(table) in self._at:
            return self._at[id(table)][0]
        d = 3 + len(table.config_names)
        head = np.zeros(k.TAB_HEAD)
        head[0] = d
        head[1:1 + d] = [g.size for g in table.grids]
        head[6:6 + d - 3] = [CONFIG_AXES.index(n) for n in table.config_names]
        flat = np.concatenate([head, *table.grids, np.asarray(table.values, dtype=float).ravel()])
        self._at[id(table)] = (self._size, table)   # the table is kept so that its id stays its own
        self._parts.append(flat)
        self._size += flat.size
        return self._at[id(table)][0]

    def array(self) -> np.ndarray:
        """Every table packed, float64, after the places of the plug-ins' addresses
        (``kernels.TAB_PLUGS``: the tables', the moving mass's, the aerodynamic moments'; ``simulate``
        writes them), 0 here."""
        return np.concatenate(self._parts)


def vehicle_row(vehicle, config, *, gyroscopic: bool, sensors: bool, noise: bool, wind_filter,
                tables: TablePack | None = None
                ) -> np.ndarray:
    """One vehicle's parameter row ``(NV + NR N,)`` in the kernels' field order; a vehicle
    with an aerodynamic table needs ``tables``, where its table is packed."""
    A = vehicle.arrays
    N = vehicle.n_arms
    r = np.zeros(k.NV + k.NR * N)
    r[k.V_MASS], r[k.V_G], r[k.V_INVM] = A.mass, A.gravity, 1.0 / A.mass
    r[k.V_J:k.V_J + 9] = A.J.ravel()
    r[k.V_JINV:k.V_JINV + 9] = A.J_inv.ravel()
    r[k.V_GYRO] = float(gyroscopic)
    r[k.V_WEIGHT] = vehicle.weight
    ap = aero_params(vehicle)
    # the controller's drag feed-forward uses linear_drag (and rotor_drag, V_RDRAG) whatever the plant's model
    r[k.V_DRAG:k.V_DRAG + 3] = ap.D
    r[k.V_PDRAG:k.V_PDRAG + 3] = ap.D if ap.kind == LINEAR else 0.0
    r[k.V_RDRAG], r[k.V_RROLL] = ap.rotor_drag, ap.rolling_moment
    r[k.V_CP:k.V_CP + 3] = ap.centre_of_pressure if ap.kind == LINEAR else 0.0
    r[k.V_TAB] = -1.0
    r[k.V_FDOBA] = 1.0      # no shortfall of its own once a rotor is out (a config sets it)
    r[k.V_FOVER] = 1.0      # and the joints commanded to the targets themselves
    if ap.kind == TABLE:
        if tables is None:
            raise InputError(f"vehicle {vehicle.name!r} has an aerodynamic table: pass tables=TablePack() to pack it")
        r[k.V_TAB] = tables.offset(ap.table)
    if config is not None:
        for off, arr in zip((k.V_KP, k.V_KI, k.V_KD, k.V_TAU, k.V_IMAX), gain_arrays(config)):
            r[off:off + 6] = arr
        r[k.V_LEAD], r[k.V_DFF] = config.lead_time, float(config.drag_feedforward)
        r[k.V_PFF] = float(config.parts_feedforward)
        dob = config.disturbance
        r[k.V_DOB] = float(dob.enabled)
        r[k.V_DOBF], r[k.V_DOBM] = dob.coefficients(config.period)
        fc = config.faults
        for off, arr in zip((k.V_FKP, k.V_FKI, k.V_FKD, k.V_FIMAX), np.array(out_gain_arrays(config))[[0, 1, 2, 4]]):
            r[off:off + 3] = arr[3:]
        r[k.V_FDET] = 0.0 if fc.speed_deficit is None else fc.speed_deficit
        r[k.V_FPRES], r[k.V_FPW], r[k.V_FTURN] = float(fc.present_state), fc.priority_weight, fc.turn_weight
        r[k.V_DOBA] = dob.actuator_coefficient(config.period)
        r[k.V_FDOBA] = fc.shortfall_coefficient(config.period)
        r[k.V_FOVER] = fc.joint_overdrive
        r[k.V_FADET] = 0.0 if fc.angle_deficit is None else fc.angle_deficit
        r[k.V_FSDR] = fc.spin_down_rate * config.period
        r[k.V_FSTK] = fc.stuck_rate * config.period
        r[k.V_FRFF] = float(fc.reaction_feedforward) / config.period
    # a Python controller sees what the built-in one would: the tuned estimate
    est = config.estimator if config is not None else EstimatorConfig.tuned()
    r[k.V_EST:k.V_KBA + 1] = (float(est.enabled), est.attitude_gain, est.position_gain, est.velocity_gain,
                              est.gyro_bias_gain, est.accel_bias_gain)
    r[k.V_KBAS], r[k.V_KBAT] = est.accel_bias_schedule
    if sensors:
        imu = ImuParams.of(vehicle.sensors.imu)
        pose = vehicle.sensors.pose
        if noise:
            sq = 1.0 / np.sqrt(imu.dt)
            r[k.V_NG], r[k.V_NA] = imu.gyro_noise_density * sq, imu.accel_noise_density * sq
            r[k.V_SG] = bias_step(0.0, 1.0, imu.gyro_random_walk, imu.gyro_tau, imu.dt)
            r[k.V_SA] = bias_step(0.0, 1.0, imu.accel_random_walk, imu.accel_tau, imu.dt)
            r[k.V_SIGP], r[k.V_SIGQ] = pose.position_noise, pose.attitude_noise
        r[k.V_PHIG] = bias_step(1.0, 0.0, 0.0, imu.gyro_tau, imu.dt)
        r[k.V_PHIA] = bias_step(1.0, 0.0, 0.0, imu.accel_tau, imu.dt)
    _wind_fields(r, wind_filter)
    if A.has_parts:
        S, J = A.parts_rest
        r[k.V_S0:k.V_S0 + 3] = -S
        r[k.V_JPR:k.V_JPR + 6] = J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2]
    rot = r[k.NV:].reshape(k.NR, N)
    rot[k.R_APREV], rot[k.R_BPREV] = 1e300, 1e300      # no detector's update yet: every joint moved
    rot[k.R_HPREV:k.R_HPREV + 3] = 1e300               # no spin momentum of an update before
    rot[k.R_RBA:k.R_RBA + 9] = A.R_BA.reshape(N, 9).T
    rot[k.R_OFF:k.R_OFF + 3] = A.offset.T
    rot[k.R_L:k.R_L + 3] = A.L.T
    rot[k.R_LP:k.R_LP + 3] = A.l.T
    rot[k.R_K], rot[k.R_B], rot[k.R_IP], rot[k.R_SPIN] = A.k, A.b, A.spin_inertia, A.spin
    sa, sb, mp = arm_parts(vehicle.arms)
    for base, s in ((k.R_SA, sa), (k.R_SB, sb)):
        for j, arr in enumerate((s.kind, s.omega_c, s.omega_n, s.zeta, s.rate_limit, s.theta_min, s.theta_max)):
            rot[base + j] = arr
    rot[k.R_IA], rot[k.R_IB] = sa.inertia, sb.inertia
    for j, (fm, fc, fi) in enumerate(((k.R_PAM, k.R_PAC, k.R_PAI), (k.R_PBM, k.R_PBC, k.R_PBI))):
        rot[fm], rot[fc:fc + 3], rot[fi:fi + 3] = A.part_mass[:, j], A.part_position[:, j].T, A.part_inertia[:, j].T
    for row, arr in zip(range(k.M_KIND, k.M_WMIN + 1),
                        (mp.kind, mp.R, mp.L, mp.K_t, mp.K_e, mp.tau_c, mp.c_v, mp.w_s, mp.J, mp.V_s, mp.V_min, mp.K_p,
                         mp.dynamic, mp.tau_up, mp.tau_down, mp.max_speed, mp.omega_min)):
        rot[row] = arr
    for row, arr in zip(range(k.M_INVR, k.M_INVTDN + 1), (mp.R, mp.J, mp.L, mp.tau_up, mp.tau_down)):
        a = np.asarray(arr, dtype=float)
        rot[row] = np.divide(1.0, a, out=np.zeros(N), where=a != 0)
    if config is not None:
        if config.allocation.method not in (AllocationMethod.EXACT, AllocationMethod.PAPER):
            raise InputError(f"the compiled controller allocates 'exact' or 'paper', not "
                             f"{config.allocation.method.value!r}; set ControllerConfig.allocation.method or use a "
                             "Python controller")
        rows, scale = _allocation_fields(vehicle, config)
        rot[k.R_AK:k.R_WCOL + 1] = rows[k.R_AK:k.R_WCOL + 1]
        rot[k.R_TMAX] = rows[k.R_TMAX]
        r[k.V_SCALE] = scale
    return r


def one_object(objs) -> bool:
    """Every entry of the non-empty sequence ``objs`` is its first, the same object (a sweep's
    shared parts: a C loop over ids, a few tenths of a ms for 10,000)."""
    return set(map(id, objs)) == {id(objs[0])}


def group_vehicles(vehicles) -> tuple[list, np.ndarray]:
    """``(representatives, group (B,) int)``: vehicles equal in everything but their body (arms,
    aero, sensors, gravity) share a group, so a sweep over mass and inertia packs one vehicle.
    Vehicles sharing those sub-objects (``model_copy(update={"body": ...})``) are grouped
    without comparing them; others are compared with each representative once."""
    v0 = vehicles[0]
    if all(one_object(list(map(attrgetter(name), vehicles))) for name in ("arms", "aero", "sensors")) and \
            all(g == v0.gravity for g in map(attrgetter("gravity"), vehicles)):
        return [v0], np.zeros(len(vehicles), dtype=np.int64)     # a sweep over bodies: no dict, no comparison
    reps: list = []
    group = np.empty(len(vehicles), dtype=np.int64)
    by_id: dict = {}
    for b, v in enumerate(vehicles):
        key = (id(v.arms), id(v.aero), id(v.sensors), v.gravity)
        g = by_id.get(key)
        if g is None:
            g = next((j for j, r in enumerate(reps) if r.gravity == v.gravity and r.arms == v.arms
                      and r.aero == v.aero and r.sensors == v.sensors), len(reps))
            if g == len(reps):
                reps.append(v)
            by_id[key] = g
        group[b] = g
    return reps, group


def body_arrays(vehicles) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(mass (B,) kg, J (B, 3, 3) kg m^2, J_inv (B, 3, 3))`` as ``Vehicle.arrays`` computes them;
    vehicles sharing an inertia tensor (a sweep over mass) convert and invert it once."""
    bodies = list(map(attrgetter("body"), vehicles))
    mass = np.fromiter(map(attrgetter("mass"), bodies), dtype=float, count=len(bodies))
    tensors = list(map(attrgetter("inertia"), bodies))
    if one_object(tensors):       # one tensor (a sweep over mass, or one vehicle)
        J = np.array(tensors[0], dtype=float).reshape(1, 3, 3)
        which = np.zeros(len(tensors), dtype=np.int64)
    else:
        _, first, which = np.unique(np.fromiter(map(id, tensors), dtype=np.int64, count=len(tensors)),
                                    return_index=True, return_inverse=True)
        J = np.array([tensors[j] for j in first], dtype=float).reshape(-1, 3, 3)
    return mass, J[which.ravel()], np.linalg.inv(J)[which.ravel()]


def pack_parameters(vehicles, configs, groups=None, *, chunk: int = 1, bodies=None, pids=None, **kw) -> np.ndarray:
    """The rows of :func:`vehicle_row` in chunks of ``chunk`` vehicles, ``(n_chunks, (NV + NR N)
    chunk)`` as ``to_chunks`` lays them out (``chunk=1``: the rows, ``(B, NV + NR N)``).  A row
    is packed once per group of vehicles equal but for their body (``groups``:
    ``group_vehicles``, found here if not given) and distinct config, and written straight
    into the chunks; the body fields (mass, J, J^-1, weight) are then set per vehicle
    (``bodies``: ``body_arrays(vehicles)``, found here if not given), and with ``pids`` (kp, ki,
    kd, i_max, each (B, 6), then the attitude's once a rotor is out, each (B, 3)) the PID gains too
    (the default gains of vehicles that differ in their body alone, packed from one config per group)."""
    reps, group = group_vehicles(vehicles) if groups is None else groups
    cid: dict = {}
    if one_object(configs):
        cid[id(configs[0])] = 0
        cfg_index = np.zeros(len(configs), dtype=np.int64)
        cfg_of = {0: configs[0]}
    else:
        cfg_index = np.array([cid.setdefault(id(c), len(cid)) for c in configs], dtype=np.int64)
        cfg_of = {cid[id(c)]: c for c in configs}
    pair, inverse = np.unique(group * len(cid) + cfg_index, return_inverse=True)
    table = widen(np.array([_packed_row(reps[p // len(cid)], cfg_of[p % len(cid)], kw) for p in pair]), k.NV,
                  vehicles[0].n_arms)
    B, F, C = len(vehicles), table.shape[1], chunk
    nc = -(-B // C)
    if len(pair) == 1:      # one row for all: one chunk copied, no per-vehicle copy to transpose
        out = aligned_empty((nc, F, C))
        out[:] = np.repeat(table[0], C).reshape(F, C)
    else:
        out = to_chunks(table[inverse.ravel()], C, align=True).reshape(nc, F, C)
    mass, J, J_inv = body_arrays(vehicles) if bodies is None else bodies
    gravity = table[inverse.ravel(), k.V_G]
    fields = [(k.V_MASS, mass), (k.V_INVM, 1.0 / mass), (k.V_J, J.reshape(-1, 9)),
              (k.V_JINV, J_inv.reshape(-1, 9)), (k.V_WEIGHT, mass * gravity)]
    if pids is not None:
        fields += list(zip((k.V_KP, k.V_KI, k.V_KD, k.V_IMAX, k.V_FKP, k.V_FKI, k.V_FKD, k.V_FIMAX), pids))
    for f, x in fields:
        x = x.reshape(B, -1)
        out[:, f:f + x.shape[1], :] = to_chunks(x, C).reshape(nc, x.shape[1], C)
    return out.reshape(nc, F * C)


def _packed_row(vehicle, config, kw: dict) -> np.ndarray:
    """``vehicle_row``, kept across calls for a vehicle without a table (the 256 latest)."""
    if vehicle.aero is not None and vehicle.aero.model == "table":
        return vehicle_row(vehicle, config, **kw)     # its row holds where this run packs its table
    key = (id(vehicle), id(config), kw["gyroscopic"], kw["sensors"], kw["noise"])
    hit = _ROWS.get(key)
    if hit is None or hit[0] is not vehicle or hit[1] is not config:
        if len(_ROWS) >= 256:
            _ROWS.pop(next(iter(_ROWS)))
        hit = _ROWS[key] = (vehicle, config, vehicle_row(vehicle, config, **kw))
    r = hit[2].copy()
    _wind_fields(r, kw["wind_filter"])
    return r


def _wind_fields(r: np.ndarray, f) -> None:
    """The wind filter's fields of a row (``plant.wind.wind_filter``)."""
    r[k.V_WMEAN:k.V_WMEAN + 3] = f.mean_W
    r[k.V_PHI:k.V_PHI + 25] = f.Phi.ravel()
    r[k.V_GAM:k.V_GAM + 25] = f.Gamma.ravel()
    r[k.V_RC:k.V_RC + 15] = (f.R_WA @ f.C).ravel()
    r[k.V_WRAMP] = f.ramp_time


@identity_cached(256)
def _rest_parts(vehicle) -> tuple:
    """A vehicle's arrays, arm params and servos at rest on their fixed angles (``initial_states``)."""
    from ..plant.servo import servo_project

    A = vehicle.arrays
    N = vehicle.n_arms
    sa, sb, mp = arm_parts(vehicle.arms)
    ta, tda = servo_project(A.alpha_fixed, np.zeros(N), A.alpha_fixed, sa)
    tb, tdb = servo_project(A.beta_fixed, np.zeros(N), A.beta_fixed, sb)
    return A, mp, np.concatenate([ta, tda, tb, tdb]), np.concatenate([A.alpha_fixed, A.beta_fixed])


def initial_states(vehicles, X0: np.ndarray, groups=None, masses=None) -> tuple[np.ndarray, np.ndarray]:
    """``engine.reference.initial_plant_state`` of every vehicle, with array operations per
    group (``groups`` as for ``pack_parameters``; ``masses`` (B,) kg, found here if not given):
    ``(z0 (B, 13 + 6N), held inputs (B, 4N))``."""
    from ..plant.motor import DC, motor_project, steady_state_voltage

    reps, group = group_vehicles(vehicles) if groups is None else groups
    B, N = len(vehicles), vehicles[0].n_arms
    mass = np.array([v.body.mass for v in vehicles], dtype=float) if masses is None else masses
    weight = mass * np.array([r.gravity for r in reps])[group]      # Vehicle.weight, a group's gravity
    z0 = np.empty((B, 13 + 6 * N))
    held = np.empty((B, 4 * N))
    z0[:, :13] = X0
    for g, rep in enumerate(reps):
        sel = np.flatnonzero(group == g) if len(reps) > 1 else slice(None)
        A, mp, servos, fixed = _rest_parts(rep)
        w0 = np.sqrt(weight[sel, None] / (N * A.k))
        volt = np.where(mp.kind == DC, np.clip(steady_state_voltage(w0, mp), mp.V_min, mp.V_s), 0.0)
        w, cur = motor_project(w0, np.zeros_like(w0), volt, w0, mp)
        cur = np.where(mp.dynamic & (mp.kind == DC), (volt - mp.K_e * w) / mp.R, cur)
        z0[sel, 13:13 + 4 * N] = servos
        z0[sel, 13 + 4 * N:13 + 5 * N] = w
        z0[sel, 13 + 5 * N:] = cur
        held[sel, :2 * N] = fixed
        held[sel, 2 * N:3 * N] = w0
        held[sel, 3 * N:] = volt
    return z0, held
