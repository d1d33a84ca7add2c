"""Plug-in kernels: features off the default path, compiled on first use.

The loop (``kernels.run_chunk``) reaches them through ``kernels._plug``, an indirect call to an
address, so that its own compile, the first flight's, types, lowers and optimises none of their
code (the paper's allocator and the aerodynamic tables were a fifth of it; the moving mass
distribution would add a third again), and its vectorised loops carry no branch for them (the
aerodynamic moments' cost every flight a quarter of a chunk's step).  Each is a C-callable
wrapper of a kernel, one per chunk width and rotor slots, cached on disk like the kernels: it
compiles once per machine, in a few seconds, the first time a flight uses the feature.

A plug-in's arguments are the arm count and six arrays as (data pointer, length) pairs, in the
order its kernel takes them.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import types

from . import kernels as k

__all__ = ["address", "compiled", "table_head"]

_SIG = types.void(types.int64, *([types.voidptr, types.int64] * k.PLUG_ARRAYS))
_DONE: dict = {}


def _paper(C: int, NM: int):
    tag0, slots = (0,) * C, (0,) * NM

    @nb.cfunc(_SIG, cache=True, error_model="numpy", boundscheck=False)
    def plug(NA, z, nz, p, n_p, u, nu, st, nst, cw, ncw, _x, _nx):
        k.paper_update((tag0, slots, NA), nb.carray(z, nz, np.float64), nb.carray(p, n_p, np.float64),
                       nb.carray(u, nu, np.float64), nb.carray(st, nst, np.int64), nb.carray(cw, ncw, np.float64))
    return plug


def _tables(C: int, NM: int):
    tag0, slots = (0,) * C, (0,) * NM

    @nb.cfunc(_SIG, cache=True, error_model="numpy", boundscheck=False)
    def plug(NA, z, nz, p, n_p, u, nu, tab, ntab, wr, nwr, s, ns):
        k.tables_add((tag0, slots, NA), nb.carray(z, nz, np.float64), nb.carray(p, n_p, np.float64),
                     nb.carray(u, nu, np.float64), nb.carray(tab, ntab, np.float64),
                     nb.carray(wr, nwr, np.float64), nb.carray(s, ns, np.float64))
    return plug


def _mass(C: int, NM: int):
    tag0, slots = (0,) * C, (0,) * NM

    @nb.cfunc(_SIG, cache=True, error_model="numpy", boundscheck=False)
    def plug(NA, z, nz, p, n_p, u, nu, kk, nk, wr, nwr, x, nx):
        # a negative arm count asks for the controller's feed-forward
        k.moving_mass((tag0, slots, abs(NA)), nb.carray(z, nz, np.float64), nb.carray(p, n_p, np.float64),
                      nb.carray(u, nu, np.float64), nb.carray(kk, nk, np.float64), nb.carray(wr, nwr, np.float64),
                      nb.carray(x, nx, np.float64), NA < 0)
    return plug


def _aero(C: int, NM: int):
    tag0, slots = (0,) * C, (0,) * NM

    @nb.cfunc(_SIG, cache=True, error_model="numpy", boundscheck=False)
    def plug(NA, z, nz, p, n_p, u, nu, wr, nwr, fw, nfw, _y, _ny):
        k.aero_add((tag0, slots, NA), nb.carray(z, nz, np.float64), nb.carray(p, n_p, np.float64),
                   nb.carray(u, nu, np.float64), nb.carray(wr, nwr, np.float64), nb.carray(fw, nfw, np.float64))
    return plug


def _faults(C: int, NM: int):
    tag0, slots = (0,) * C, (0,) * NM

    @nb.cfunc(_SIG, cache=True, error_model="numpy", boundscheck=False)
    def plug(NA, z, nz, p, n_p, u, nu, st, nst, cw, ncw, q, nq):
        k.faults_update((tag0, slots, NA), nb.carray(z, nz, np.float64), nb.carray(p, n_p, np.float64),
                        nb.carray(u, nu, np.float64), nb.carray(st, nst, np.int64), nb.carray(cw, ncw, np.float64),
                        nb.carray(q, nq, np.float64))
    return plug


def _torque(C: int, NM: int):
    tag0, slots = (0,) * C, (0,) * NM

    @nb.cfunc(_SIG, cache=True, error_model="numpy", boundscheck=False)
    def plug(NA, z, nz, p, n_p, u, nu, tq, ntq, _x, _nx, _y, _ny):
        k.rotor_torques((tag0, slots, NA), nb.carray(z, nz, np.float64), nb.carray(p, n_p, np.float64),
                        nb.carray(u, nu, np.float64), nb.carray(tq, ntq, np.float64))
    return plug


_MAKERS = {"paper": _paper, "tables": _tables, "mass": _mass, "aero": _aero, "faults": _faults, "torque": _torque}


def address(name: str, C: int, NM: int) -> int:
    """The address of plug-in ``name`` ("paper", "tables", "mass", "aero", "faults", "torque") for chunk width ``C`` and ``NM`` rotor
    slots, compiled (or loaded from the cache) on first use, with the compile notice."""
    key = (name, C, NM)
    if key not in _DONE:
        from .compiling import compile_notice

        with compile_notice(f"the engine's {name} plug-in"):
            _DONE[key] = _MAKERS[name](C, NM)
    return _DONE[key].address


def compiled() -> int:
    """How many plug-ins this process holds (each compiled or loaded once)."""
    return len(_DONE)


def table_head(C: int, NM: int, *, tables: bool = False, mass: bool = False, aero: bool = False,
               torque: bool = False) -> np.ndarray:
    """``TAB``'s head (``kernels.TAB_PLUGS`` addresses) for a call of the kernels outside
    ``simulate`` (tests, benchmarks): the plug-ins asked for compiled, the others 0."""
    head = np.zeros(k.TAB_PLUGS)
    if tables:
        head[0] = float(address("tables", C, NM))
    if mass:
        head[1] = float(address("mass", C, NM))
    if aero:
        head[2] = float(address("aero", C, NM))
    if torque:
        head[3] = float(address("torque", C, NM))
    return head
