"""Aerodynamic force and torque on the body, from the airspeed.

Airspeed: ``v_air_B = v_B - R_WB^T v_wind_W`` (m/s, ``(..., 3)``; :func:`airspeed_B`) at the
centre of mass; at a point ``r`` of the body it is ``v_air_B + omega_B x r``.

* linear drag (the default): the hull's ``F_B = -D * v_cp`` per body axis, ``D = linear_drag``
  (N/(m/s), ``(3,)``), of the airspeed ``v_cp = v_air_B + omega_B x r_cp`` at the centre of
  pressure ``r_cp`` (``Aero.centre_of_pressure``), where it acts: ``M_B = r_cp x F_B``
  (0 for ``r_cp = 0``).
* lookup table (the paper's Sec. 4: "a lookup table that relates quadrotor configuration and
  velocities"): ``(F_B, M_B)`` interpolated multilinearly from a table on a regular grid over
  ``(u, v, w) = v_air_B`` and, optionally, configuration axes.  The configuration this package
  defines is ``dx, dy``: the body-x and body-y components of the rotors' mean thrust direction
  (:func:`aero_configuration`), which sets how the rotor disks meet the air.  Inside the grid:
  exact at the nodes, linear along each axis between them.  Outside: each coordinate is
  clamped to its axis range, so the table holds its edge values (a stated policy, chosen
  because extrapolating a quadratic drag linearly is no better and can change sign).

* rotor drag, with either model (:func:`rotor_drag_wrench`): the first-order rotor drag of
  Martin and Salauen ("The True Role of Accelerometer Feedback in Quadrotor Control", ICRA
  2010), as RotorS's motor model applies it (Furrer et al., "RotorS - A Modular Gazebo MAV
  Simulator Framework", Robot Operating System, Springer 2016): each rotor ``i`` at its hub
  ``r_i`` (``model.kinematics.rotor_position``, which moves with the joints), of speed ``w_i``
  and thrust direction ``n_i`` (the tilt sets its plane), meets the air at
  ``v_i = v_air_B + omega_B x r_i``, whose in-plane part ``v_perp = v_i - (v_i . n_i) n_i``
  gives the drag ``F_i = -lambda_1 |w_i| v_perp`` at the hub (moment ``r_i x F_i``) and the
  rolling moment ``-mu_1 |w_i| v_perp`` (the source's form: along the in-plane airspeed,
  whatever the spin direction).  ``lambda_1 = rotor_drag``, ``mu_1 = rolling_moment``.

Table file (CSV; ``#`` lines are comments and carry the source): a header
``u,v,w[,<config axes>],Fx,Fy,Fz,Mx,My,Mz`` then one row per grid node, every combination of
the axis values exactly once, in any order.  Units m/s, N, N m, body axes.

Interpolation, per axis with nodes ``g_0 < ... < g_{n-1}``: ``x_c = clip(x, g_0, g_{n-1})``,
``j = min(max(searchsorted(g, x_c, 'right') - 1, 0), n - 2)``,
``t = (x_c - g_j) / (g_{j+1} - g_j)``; the value is the sum over the ``2^d`` corners
``c in {0,1}^d`` of ``prod_k w_{c_k}(t_k) T[j + c]`` with ``w_0(t) = 1 - t``, ``w_1(t) = t``.
"""

from __future__ import annotations

import math
from os import PathLike
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources

import numpy as np

from ..errors import InputError
from ..files import atomic_path, check_output_file, read_text
from ..model.rotations import quat_to_rot
from ..validation import QUAT, ROTORS, VEC3, VEHICLE, Arg, checked

__all__ = [
    "AeroTable", "AeroParams", "aero_params", "load_aero_table", "interpolate_table", "linear_drag",
    "aero_wrench", "airspeed_B", "hull_drag_table", "rotor_hull_drag_table", "write_aero_table",
    "aero_configuration", "shipped_tables", "MAX_TABLE_BYTES", "NONE", "LINEAR", "TABLE",
    "rotor_drag_wrench", "hover_drag",
]

NONE, LINEAR, TABLE = 0, 1, 2
AXES = ("u", "v", "w")
WRENCH = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
COLUMNS = AXES + WRENCH
CONFIG_AXES = ("dx", "dy")
"""Configuration axes this package knows how to compute (:func:`aero_configuration`)."""


@dataclass(frozen=True)
class AeroTable:
    """A wrench table on a regular grid over airspeed and, optionally, configuration."""

    u: np.ndarray
    """Grid of body-x airspeed, m/s, strictly increasing, ``(nu,)``."""
    v: np.ndarray
    """Grid of body-y airspeed, m/s, ``(nv,)``."""
    w: np.ndarray
    """Grid of body-z airspeed, m/s, ``(nw,)``."""
    values: np.ndarray
    """``(nu, nv, nw, *n_config, 6)``: ``F_B`` (N) then ``M_B`` (N m)."""
    source: str = ""
    config_names: tuple[str, ...] = ()
    """Names of the configuration axes, a subset of ``CONFIG_AXES`` in that order."""
    config_grids: tuple[np.ndarray, ...] = ()

    def __post_init__(self):
        if len(self.config_names) != len(self.config_grids):
            raise InputError("aero table: one grid per configuration axis")
        unknown = [n for n in self.config_names if n not in CONFIG_AXES]
        if unknown:
            raise InputError(f"aero table: unknown configuration axis; known: {', '.join(CONFIG_AXES)}")
        for name, g in zip(AXES + self.config_names, self.grids):
            if g.ndim != 1 or g.size < 2 or np.any(np.diff(g) <= 0):
                raise InputError(f"aero table axis {name} needs at least 2 strictly increasing nodes")
        shape = tuple(g.size for g in self.grids) + (6,)
        if self.values.shape != shape:
            raise InputError(f"aero table values have shape {self.values.shape}, expected {shape}")

    @property
    def grids(self) -> tuple[np.ndarray, ...]:
        return (self.u, self.v, self.w) + tuple(self.config_grids)


@dataclass(frozen=True)
class AeroParams:
    kind: int
    """0 none, 1 linear drag, 2 table."""
    D: np.ndarray
    """Linear drag per body axis, N/(m/s), ``(3,)``."""
    table: AeroTable | None
    rotor_drag: float = 0.0
    """``lambda_1``, N/((m/s) (rad/s)) (:func:`rotor_drag_wrench`)."""
    rolling_moment: float = 0.0
    """``mu_1``, N m/((m/s) (rad/s))."""
    centre_of_pressure: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """Where the linear drag acts, body axes, m, ``(3,)``."""


MAX_TABLE_BYTES = 16 << 20
"""Largest aero table file, bytes."""


def shipped_tables() -> list[str]:
    """Names of the tables shipped in ``tiltcopter/data``."""
    return sorted(p.name for p in resources.files("tiltcopter").joinpath("data").iterdir() if p.name.endswith(".csv"))


def _resolve(name: str):
    """The file a table name stands for: a shipped table (never shadowed by a file of the
    working folder), else the path itself."""
    if name in shipped_tables():
        return resources.files("tiltcopter").joinpath("data").joinpath(name)
    return name


def _read(name: str) -> str:
    f = _resolve(name)
    if f is not name:
        return f.read_text(encoding="utf-8")
    return read_text(name, what="aero table (CSV)", max_bytes=MAX_TABLE_BYTES, suffixes=(".csv",))


@lru_cache(maxsize=16)
@checked(name=Arg("type", types=(str,)))
def load_aero_table(name: str) -> AeroTable:
    """Read a table file (a shipped name in ``tiltcopter/data``, or a path); see the module doc for the format.

    The file must be a regular ``.csv`` file of at most ``MAX_TABLE_BYTES``; errors name the row
    and column at fault, never the file's content.
    """
    text = _read(name)
    lines = text.splitlines()
    comments = [ln[1:].strip() for ln in lines if ln.startswith("#")]
    numbered = [(i + 1, ln) for i, ln in enumerate(lines) if ln.strip() and not ln.startswith("#")]
    if not numbered:
        raise InputError(f"aero table {name}: no header line (u,v,w[,<config axes>],{','.join(WRENCH)})")
    header = tuple(c.strip() for c in numbered[0][1].split(","))
    config = header[3:-6]
    if header[:3] != AXES or header[-6:] != WRENCH or len(header) < 9:
        raise InputError(f"aero table {name}: line {numbered[0][0]} is not the header "
                         f"u,v,w[,<config axes>],{','.join(WRENCH)}")
    unknown = [k + 4 for k, c in enumerate(config) if c not in CONFIG_AXES]
    if unknown or len(set(config)) != len(config):
        raise InputError(f"aero table {name}: header column {unknown[0] if unknown else 4} is not a distinct "
                         f"configuration axis ({', '.join(CONFIG_AXES)})")
    n_col = len(header)
    rows = []
    for number, ln in numbered[1:]:
        cells = ln.split(",")
        if len(cells) != n_col:
            raise InputError(f"aero table {name}: line {number} has {len(cells)} cells, not {n_col}")
        try:
            rows.append([float(x) for x in cells])
        except ValueError:
            raise InputError(f"aero table {name}: line {number} holds a cell that is not a number") from None
    data = np.array(rows, dtype=float).reshape(len(rows), n_col)
    if not np.all(np.isfinite(data)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(data), axis=1))[0])
        raise InputError(f"aero table {name}: line {numbered[1 + bad][0]} holds a non-finite number")
    d = n_col - 6
    grids = [np.unique(data[:, k]) for k in range(d)]
    n = tuple(g.size for g in grids)
    if data.shape[0] != math.prod(n):      # checked before the grid is allocated
        raise InputError(f"aero table {name}: {data.shape[0]} rows do not fill the {'x'.join(map(str, n))} grid once")
    idx = tuple(np.searchsorted(g, data[:, k]) for k, g in enumerate(grids))
    values = np.full(n + (6,), np.nan)
    values[idx] = data[:, d:]
    if np.isnan(values).any():
        raise InputError(f"aero table {name}: some grid nodes are missing (a node appears twice)")
    return AeroTable(*grids[:3], values=values, source=" ".join(comments), config_names=config,
                     config_grids=tuple(grids[3:]))


@checked(vehicle=VEHICLE)
def aero_params(vehicle) -> AeroParams:
    a = vehicle.aero
    if a is None:
        return AeroParams(NONE, np.zeros(3), None)
    extra = dict(rotor_drag=float(a.rotor_drag), rolling_moment=float(a.rolling_moment),
                 centre_of_pressure=np.asarray(a.centre_of_pressure, dtype=float))
    if a.model == "table":
        return AeroParams(TABLE, np.asarray(a.linear_drag, dtype=float), load_aero_table(a.table), **extra)
    return AeroParams(LINEAR, np.asarray(a.linear_drag, dtype=float), None, **extra)


def hover_drag(vehicle) -> np.ndarray:
    """The vehicle's whole drag per body axis at the level hover, N/(m/s), ``(3,)``: ``linear_drag``
    plus, with rotor drag, the rotors' in-plane drag ``N lambda_1 w_hover`` in body x and y
    (rotors at rest, ``w_hover`` the speed at which every rotor carries ``m g / N``)."""
    a = vehicle.aero
    if a is None:
        return np.zeros(3)
    D = np.asarray(a.linear_drag, dtype=float).copy()
    if a.rotor_drag:
        A = vehicle.arrays
        w_hover = np.sqrt(A.mass * A.gravity / (vehicle.n_arms * A.k))
        D[:2] += a.rotor_drag * float(np.sum(w_hover))
    return D


def rotor_drag_wrench(vehicle, alpha, beta, omega, v_air_B, omega_B, params: AeroParams
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The rotors' drag and rolling moments (module doc), summed: ``(F_B, M_B)``, N and N m,
    each ``(..., 3)``; ``alpha``, ``beta``, ``omega`` ``(..., N)``, ``v_air_B`` and ``omega_B``
    ``(..., 3)``."""
    from ..model.kinematics import rotor_position, thrust_direction

    n = thrust_direction(vehicle, alpha, beta)
    r = rotor_position(vehicle, alpha, beta)
    v = np.asarray(v_air_B, dtype=float)[..., None, :] + np.cross(np.asarray(omega_B, dtype=float)[..., None, :], r)
    perp = v - np.sum(v * n, axis=-1, keepdims=True) * n
    aw = np.abs(np.asarray(omega, dtype=float))[..., None]
    F = -params.rotor_drag * aw * perp
    M = np.cross(r, F) - params.rolling_moment * aw * perp
    return F.sum(axis=-2), M.sum(axis=-2)


@checked(v_B=VEC3, q_WB=QUAT, wind_W=VEC3(scalar=True))
def airspeed_B(v_B, q_WB, wind_W=0.0) -> np.ndarray:
    """Body-axis airspeed ``v_B - R_WB^T wind_W``, m/s, ``(..., 3)``."""
    R = quat_to_rot(np.asarray(q_WB, dtype=float))
    wind = np.broadcast_to(wind_W, np.broadcast_shapes(np.shape(v_B), np.shape(wind_W)))
    return np.asarray(v_B, dtype=float) - np.einsum("...ji,...j->...i", R, wind)


def _axis(g, x):
    xc = np.minimum(np.maximum(x, g[0]), g[-1])
    j = np.minimum(np.maximum(np.searchsorted(g, xc, side="right") - 1, 0), g.size - 2)
    t = (xc - g[j]) / (g[j + 1] - g[j])
    return j, t


@checked(table=Arg("type", types=(AeroTable,)), v_air_B=VEC3, config=Arg(optional=True, broadcast=False))
def interpolate_table(table: AeroTable, v_air_B, config=None) -> np.ndarray:
    """Multilinear interpolation with clamping, ``(..., 6)``: ``F_B`` (N) and ``M_B`` (N m).

    ``config`` (..., n_config) gives the configuration coordinates (``table.config_names``);
    a table with configuration axes needs it.
    """
    x = np.asarray(v_air_B, dtype=float)
    coords = [x[..., 0], x[..., 1], x[..., 2]]
    if table.config_names:
        if config is None:
            raise InputError(f"this aero table also runs over {', '.join(table.config_names)}: pass config "
                             "(tiltcopter.plant.aero.aero_configuration)")
        c = np.asarray(config, dtype=float)
        if c.shape[-1] != len(table.config_names):
            raise InputError(f"config must end in {len(table.config_names)} values ({', '.join(table.config_names)})")
        coords += [c[..., k] for k in range(c.shape[-1])]
    coords = np.broadcast_arrays(*coords)
    axes = [_axis(g, xk) for g, xk in zip(table.grids, coords)]
    out = np.zeros(coords[0].shape + (6,))
    T = table.values
    d = len(axes)
    for corner in range(2 ** d):
        weight = 1.0
        index = []
        for k, (j, t) in enumerate(axes):
            bit = (corner >> k) & 1
            weight = weight * (t if bit else 1.0 - t)
            index.append(j + bit)
        out += np.asarray(weight)[..., None] * T[tuple(index)]
    return out


@checked("vehicle", vehicle=VEHICLE, alpha=ROTORS, beta=ROTORS)
def aero_configuration(vehicle, alpha, beta) -> np.ndarray:
    """``(dx, dy)``: body-x and body-y components of the rotors' mean thrust direction, ``(..., 2)``."""
    from ..model.kinematics import thrust_direction

    d = thrust_direction(vehicle, alpha, beta).mean(axis=-2)
    return d[..., :2]


@checked(v_air_B=VEC3, D=VEC3(scalar=True, lo=0.0))
def linear_drag(v_air_B, D) -> np.ndarray:
    """``-D * v_air_B``, N, ``(..., 3)``."""
    return -np.asarray(D, dtype=float) * np.asarray(v_air_B, dtype=float)


@checked(v_air_B=VEC3, params=Arg("type", types=(AeroParams,)), config=Arg(optional=True, broadcast=False),
         omega_B=VEC3(optional=True))
def aero_wrench(v_air_B, params: AeroParams, config=None, omega_B=None) -> tuple[np.ndarray, np.ndarray]:
    """The hull's ``(F_B, M_B)`` about the centre of mass, N and N m, each ``(..., 3)``, without
    the rotors' drag (:func:`rotor_drag_wrench`); ``config`` as :func:`interpolate_table` (for
    a table with configuration axes); ``omega_B`` (rad/s, ``(..., 3)``; None: 0) moves the air
    at the centre of pressure."""
    x = np.asarray(v_air_B, dtype=float)
    if params.kind == TABLE:
        fm = interpolate_table(params.table, x, config)
        return fm[..., :3], fm[..., 3:]
    if params.kind == LINEAR:
        r = params.centre_of_pressure
        if omega_B is not None:
            x = x + np.cross(np.asarray(omega_B, dtype=float), r)
        F = linear_drag(x, params.D)
        return F, np.cross(np.broadcast_to(r, F.shape), F)
    return np.zeros_like(x), np.zeros_like(x)


@checked(size=Arg(shape=(3,), lo=0.0, broadcast=False), nodes=Arg(ndim=1, broadcast=False), drag_coefficient=Arg("number", lo=0.0),
         air_density=Arg("number", lo=0.0))
def hull_drag_table(size, nodes, *, drag_coefficient=1.05, air_density=1.225) -> AeroTable:
    """Quadratic drag of a box hull, tabulated: ``F_i = -rho C_d A_i u_i |u_i| / 2``, no torque.

    ``size`` (3,) m gives the frontal areas ``A_x = s_y s_z``, ``A_y = s_x s_z``,
    ``A_z = s_x s_y``; ``nodes`` (m/s) is used on all three axes.  The shipped table
    ``hull-drag.csv`` is this function for the double-tilt hull.
    """
    sx, sy, sz = (float(s) for s in size)
    A = np.array([sy * sz, sx * sz, sx * sy])
    g = np.asarray(nodes, dtype=float)
    U, V, W = np.meshgrid(g, g, g, indexing="ij")
    vel = np.stack([U, V, W], axis=-1)
    F = -0.5 * air_density * drag_coefficient * A * vel * np.abs(vel)
    values = np.concatenate([F, np.zeros_like(F)], axis=-1)
    return AeroTable(g.copy(), g.copy(), g.copy(), values)


def rotor_hull_drag_table(vehicle, nodes, config_nodes, *, rotor_drag: float, hover_speed: float,
                          drag_coefficient=1.05, air_density=1.225) -> AeroTable:
    """Hull drag (:func:`hull_drag_table`) plus the rotors' in-plane drag, over ``(u, v, w, dx, dy)``.

    Every rotor points along ``n = (dx, dy, sqrt(1 - dx^2 - dy^2))`` in body axes (the mean
    direction, taken as common) and spins at ``hover_speed`` (rad/s); its drag is the linear
    rotor drag of RotorS's motor model, ``F_i = -rotor_drag hover_speed (v - (v . n) n)``, acting
    at the rotor centre ``r_i`` of the joint angles that point it along ``n``, so the table
    also holds the torque ``sum r_i x F_i``.  ``config_nodes`` are used for both ``dx`` and ``dy``
    and must keep ``dx^2 + dy^2 < 1``.
    """
    from ..model.kinematics import rotor_position

    hull = hull_drag_table(vehicle.body.size, nodes, drag_coefficient=drag_coefficient, air_density=air_density)
    c = np.asarray(config_nodes, dtype=float)
    if 2 * np.max(c**2) >= 1:
        raise InputError("config_nodes must keep dx^2 + dy^2 < 1 (a thrust direction with a positive z part)")
    g = hull.u
    A = vehicle.arrays
    values = np.zeros((g.size,) * 3 + (c.size, c.size, 6))
    vel = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1)
    for i, dx in enumerate(c):
        for j, dy in enumerate(c):
            n = np.array([dx, dy, np.sqrt(1 - dx * dx - dy * dy)])
            n_arm = np.einsum("nji,j->ni", A.R_BA, n)  # R_BA^T n, the direction in each arm frame
            b = np.arccos(np.clip(-n_arm[:, 0], -1, 1))
            a = np.arctan2(n_arm[:, 2], n_arm[:, 1])
            r = rotor_position(vehicle, a, b)
            perp = vel - (vel @ n)[..., None] * n
            F_one = -rotor_drag * hover_speed * perp
            F = hull.values[..., :3] + vehicle.n_arms * F_one
            M = np.sum(np.cross(r[None, None, None], F_one[..., None, :]), axis=-2)
            values[:, :, :, i, j, :3] = F
            values[:, :, :, i, j, 3:] = M
    return AeroTable(g.copy(), g.copy(), g.copy(), values, config_names=CONFIG_AXES, config_grids=(c.copy(), c.copy()))


@checked(path=Arg("type", types=(str, PathLike)), table=Arg("type", types=(AeroTable,)), comment=Arg("type", types=(str,)))
def write_aero_table(path, table: AeroTable, comment: str) -> None:
    """Write ``table`` in the CSV format of the module doc, with ``comment`` lines first."""
    check_output_file(path, "write_aero_table: path")
    lines = [f"# {ln}" for ln in comment.splitlines()] + [",".join(AXES + table.config_names + WRENCH)]
    grids = table.grids
    for index in np.ndindex(*(g.size for g in grids)):
        vals = [g[k] for g, k in zip(grids, index)] + list(table.values[index])
        lines.append(",".join(repr(float(x)) for x in vals))
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
