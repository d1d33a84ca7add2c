"""The fields of the per-chunk arrays: ``P``'s vehicle (``V_*``) and rotor (``R_*``, ``M_*``)
fields, the measurement's and estimator's (``Y_*``), the exit codes and the tolerances."""

from __future__ import annotations

import math

__all__ = ["ANGLE_TOL", "AXIS_TOL", "BIAS_IMU", "BIAS_IMU_AT", "BIAS_POSE", "BIAS_POSE_AT", "DIVERGED",
           "EXACT", "FINISHED", "HIT_GROUND", "INV_TWO_PI", "KIND_ALPHA", "KIND_BETA", "KIND_BOTH",
           "KIND_FIXED", "LEFT_BOUNDS", "M_CV", "M_DYN", "M_INVJ", "M_INVL", "M_INVR", "M_INVTDN",
           "M_INVTUP", "M_J", "M_KE", "M_KIND", "M_KP", "M_KT", "M_L", "M_R", "M_TC", "M_TDN", "M_TUP",
           "M_VMIN", "M_VS", "M_WMAX", "M_WMIN", "M_WS", "NMEAS", "NON_FINITE", "NPID", "NR", "NREF", "NV",
           "NWR", "NX", "NY", "PAPER", "PLUG_FAULTS", "PLUG_PAPER", "RUNNING", "R_AFIX", "R_AK", "R_AMAX",
           "R_AMIN", "R_APREV", "R_ATILT", "R_B", "R_BFIX", "R_BIDIR", "R_BMAX", "R_BMIN", "R_BPREV",
           "R_BTILT", "R_C", "R_E", "R_HPREV", "R_IA", "R_IB", "R_IP", "R_K", "R_L", "R_LP", "R_OFF", "R_PAC", "R_PAI",
           "R_PAM", "R_PBC", "R_PBI", "R_PBM", "R_PROJ", "R_RBA", "R_RHO", "R_SA", "R_SB", "R_SPIN",
           "R_TMAX", "R_WCOL", "R_Y", "TAB_PLUGS", "TWO_PI", "V_CP", "V_DFF", "V_DOB", "V_DOBA", "V_DOBF",
           "V_DOBM", "V_DRAG", "V_EST", "V_FADET", "V_FDET", "V_FDOBA", "V_FIMAX", "V_FKD", "V_FKI", "V_FKP",
           "V_FMD", "V_FMDON", "V_FOVER", "V_FPRES", "V_FPW", "V_FRAMP", "V_FRAMPW", "V_FRFF", "V_FSDR", "V_FSTK",
           "V_FTURN", "V_G", "V_GAM", "V_GYRO", "V_IMAX", "V_INVM", "V_J", "V_JINV", "V_JPR", "V_KBA",
           "V_KBAS", "V_KBAT", "V_KBG", "V_KD", "V_KI", "V_KP", "V_KPOS", "V_KQ", "V_KVEL", "V_LEAD",
           "V_MASS", "V_NA", "V_NG", "V_PDRAG", "V_PFF", "V_PHI", "V_PHIA", "V_PHIG", "V_RC", "V_RDRAG",
           "V_RROLL", "V_S0", "V_SA", "V_SCALE", "V_SG", "V_SIGP", "V_SIGQ", "V_TAB", "V_TAU", "V_WEIGHT",
           "V_WMEAN", "V_WRAMP", "Y_EBA", "Y_EBG", "Y_EK", "Y_EP", "Y_EQ", "Y_ERING", "Y_EV", "Y_EW",
           "bias_fields", "y_fields"]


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


V_FOVER = 188      # the joints' overdrive once a rotor is out (control.config.FaultConfig.joint_overdrive; 1: none)


V_FADET = 189      # the detector's angle deficit (FaultConfig.angle_deficit), rad (0: none)


# a rotor out for a joint's angle deficit (its motor healthy): its speed command's decrement per
# control update (FaultConfig.spin_down_rate times the period), that rotor (1 + its index, 0: none)
# and its last speed command (rad/s)
V_FSDR, V_FRAMP, V_FRAMPW = 190, 191, 192


V_FSTK = 193       # the angle deficit's joint at rest: moved less than this since the last update, rad


# once a rotor is out, its motor's reaction fed forward (FaultConfig.reaction_feedforward): 1 over
# the control period (0: off)
V_FRFF = 194


NV = 195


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


# the joints' measured angles at the detector's last update (its angle deficit's; 1e300 before one)
R_APREV, R_BPREV = 123, 124


# the rotors' spin momentum s I_s w R_BA d (3, body axes) at the last control update, for the
# reaction feed-forward (1e300 before one)
R_HPREV = 125


NR = 128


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
