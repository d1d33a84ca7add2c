"""Faults in flight: the scenario's events applied at their steps, and the failed-rotor
detector."""

from __future__ import annotations

import math

import numba as nb

from .compiler import _LEAF
from .layout import (
    M_INVL,
    M_INVR,
    M_R,
    M_VMIN,
    M_VS,
    M_WMAX,
    M_WMIN,
    NV,
    R_AFIX,
    R_APREV,
    R_ATILT,
    R_B,
    R_BFIX,
    R_BPREV,
    R_BTILT,
    R_HPREV,
    R_IP,
    R_RBA,
    R_SA,
    R_SB,
    R_SPIN,
    R_WCOL,
    RUNNING,
    V_DOBA,
    V_FADET,
    V_FDET,
    V_FDOBA,
    V_FIMAX,
    V_FKD,
    V_FKI,
    V_FKP,
    V_FRAMP,
    V_FRAMPW,
    V_FRFF,
    V_FSTK,
    V_IMAX,
    V_KD,
    V_KI,
    V_KP,
)

__all__ = ["FAULT_BRAKE", "FAULT_COAST", "FAULT_STUCK_ALPHA", "FAULT_STUCK_BETA", "FAULT_TOLD", "OPEN_R",
           "_out_gains", "apply_faults", "detect_faults",
           "reaction_feedforward"]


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
    its weight column 0, the attitude gains for a rotor out); where none is and ``V_FADET`` is set,
    the rotor one of whose tilting joints, having turned less than ``V_FSTK`` since the last update
    (``R_APREV``, ``R_BPREV``), is farthest from its held command, if by more (a stuck servo)."""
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
            athr = P[V_FADET * C + b]
            if worst == -1 and athr > 0.0:
                gap = athr
                tol = P[V_FSTK * C + b]
                for i in range(NA):
                    for s in range(2):
                        if P[(NV + (R_ATILT if s == 0 else R_BTILT) * N) * C + i * C + b] > 0.5:
                            th = Z[(13 + 2 * s * N) * C + i * C + b]
                            o = (NV + (R_APREV if s == 0 else R_BPREV) * N) * C + i * C + b
                            d = abs(U[(s * N) * C + i * C + b] - th)
                            if d > gap and abs(th - P[o]) < tol:
                                worst, gap = i, d
                            P[o] = th
                if worst >= 0:
                    # its motor healthy: spun down from its held command (_present)
                    P[V_FRAMP * C + b] = float(worst + 1)
                    P[V_FRAMPW * C + b] = U[(2 * N) * C + worst * C + b]
            if worst >= 0:
                P[(NV + R_WCOL * N) * C + worst * C + b] = 0.0
                _out_gains(P, C, b)


@nb.njit(forceinline=True, **_LEAF)
def reaction_feedforward(P, N, NA, C, b, Z, w6, out):
    """Twin of ``Controller._reaction`` for vehicle ``b`` (``V_FRFF``, 1 over the control period):
    each rotor's spin momentum ``h = s I_s w R_BA d(alpha, beta)`` at the servos' angles and the
    measured speeds (``Z``) kept for the next update (``R_HPREV``); with a rotor ``out``, the torque
    in ``w6`` less each out rotor's motor torque on the body, which the allocation leaves out:
    its momentum's rate of change since the last update and its drag torque ``s b w|w| d``."""
    g = P[V_FRFF * C + b]
    for i in range(NA):
        def p(f):
            return P[(NV + f * N) * C + i * C + b]
        a = Z[13 * C + i * C + b] if p(R_ATILT) > 0.5 else p(R_AFIX)
        be = Z[(13 + 2 * N) * C + i * C + b] if p(R_BTILT) > 0.5 else p(R_BFIX)
        w = Z[(13 + 4 * N) * C + i * C + b]
        sb = math.sin(be)
        d0, d1, d2 = -math.cos(be), math.cos(a) * sb, math.sin(a) * sb
        off = out and p(R_WCOL) == 0.0
        for r in range(3):
            D = p(R_RBA + 3 * r) * d0 + p(R_RBA + 3 * r + 1) * d1 + p(R_RBA + 3 * r + 2) * d2
            h = p(R_SPIN) * p(R_IP) * w * D
            o = (NV + (R_HPREV + r) * N) * C + i * C + b
            if off and P[o] < 1e299:
                w6[3 + r] -= g * (h - P[o]) + p(R_SPIN) * p(R_B) * w * abs(w) * D
            P[o] = h
