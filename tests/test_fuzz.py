"""Fuzzing with a fixed seed: bad vehicle files and bad command lines end in a clean refusal.

Every case must end in the project's own error (``DescriptionError`` / ``InputError``; exit 2 on
one line from the CLI) or be accepted; none may end in a foreign exception or outlast its time
limit, and a vehicle that is accepted must then fly a short closed loop without producing NaN.
The counts of each outcome are printed by the last test (``-s``) and checked to reach 500 cases.
"""

from __future__ import annotations

import collections
import contextlib
import copy
import io
import re
import signal

import pytest
import tomllib
from importlib import resources

import numpy as np
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

import tiltcopter as tc
import tiltcopter.sweep as sweep_mod
from tiltcopter.cli import main
from tiltcopter.engine import ExitStatus
from tiltcopter.errors import DescriptionError, InputError
from tiltcopter.efficiency import hover_cost
from tiltcopter.passage import tunnel_clearance
from tiltcopter.scenario import PaperManoeuvre

SEED = 20261218
LIMIT_S = 20            # per case: a hang fails the case
COUNTS: collections.Counter = collections.Counter()
PRESETS = {n: resources.files("tiltcopter.vehicles").joinpath(f"{n}.toml").read_text() for n in tc.presets()}
FUZZ = settings(max_examples=200, deadline=None, database=None, derandomize=False,
                suppress_health_check=list(HealthCheck), print_blob=True)


class Hang(BaseException):
    """A case ran past ``LIMIT_S``."""


@pytest.fixture(scope="module", autouse=True)
def compiled_once():
    """The kernels and the plug-ins accepted vehicles can reach are compiled (or loaded) before any
    case is timed: a case's limit is for the case, not for a first compile on a fresh cache."""
    from tiltcopter.engine.compiling import warm

    warm()


@contextlib.contextmanager
def time_limit(seconds=LIMIT_S):
    def fire(signum, frame):
        raise Hang(f"case ran past {seconds} s")
    old = signal.signal(signal.SIGALRM, fire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def fly(v: tc.Vehicle, kind: str) -> None:
    """An accepted vehicle flies 0.2 s of hover; it may stop (diverge, fall) but never go NaN."""
    try:
        res = tc.simulate(v, 0.2, x0=np.r_[0, 0, 1.0, 0, 0, 0, 1, np.zeros(6)], seeds=[1])
    except InputError:
        COUNTS[f"{kind}: accepted, then refused by simulate"] += 1
        return
    status, t_exit = res.exit_status(0)
    assert status != ExitStatus.NON_FINITE, f"accepted vehicle went non-finite at t={t_exit}"
    # a stopped vehicle's samples are NaN from its exit on (the state past the envelope is not logged)
    alive = res.t <= t_exit + 1e-12 if status == ExitStatus.FINISHED else res.t < t_exit - 1e-12
    for f in ("state", "servo", "motor", "commands", "wrench"):
        assert np.isfinite(getattr(res, f)[0, alive]).all(), f"accepted vehicle produced NaN in {f}"
    COUNTS[f"{kind}: accepted and flew ({status.name.lower()})"] += 1


def check_vehicle(load, kind: str) -> None:
    with time_limit():
        try:
            v = load()
        except DescriptionError as e:
            msg = str(e)
            assert msg and "\n" not in msg and len(msg) < 2000, msg
            COUNTS[f"{kind}: refused cleanly"] += 1
            return
        fly(v, kind)


# ---- vehicle files as text ----------------------------------------------------------------
TOML_VALUES = st.sampled_from([
    "nan", "inf", "-inf", "+nan", "1e308", "-1e308", "1e200", "9e18", "-1", "0", "-0.0", "1e-320",
    "123456789012345678901234567890", "true", '"text"', "'1.0'", "[]", "[1, 2]", "[[1, 2, 3]]",
    "{ a = 1 }", "1979-05-27T07:32:00Z", "[" * 200 + "]" * 200, "[" + ", ".join(["1.0"] * 5000) + "]",
    '"' + "x" * 5000 + '"', '"\\u0000"', '"<script>alert(1)</script>"', '"$\\\\frac{$"', "0x7fffffffffffffff",
])
LINE = re.compile(r"^(\s*[A-Za-z_][\w-]*\s*=\s*)([^#\n]+?)(\s*(#.*)?)$", re.M)


@st.composite
def damaged_toml(draw) -> bytes:
    text = PRESETS[draw(st.sampled_from(sorted(PRESETS)))]
    how = draw(st.sampled_from(["value", "value", "value", "cut", "insert", "bytes", "dup", "unknown", "deep",
                                "truncate", "radian_key"]))
    if how == "value":
        lines = list(LINE.finditer(text))
        m = lines[draw(st.integers(0, len(lines) - 1))]
        text = text[:m.start(2)] + draw(TOML_VALUES) + text[m.end(2):]
    elif how == "cut":
        i = draw(st.integers(0, len(text) - 1))
        text = text[:i] + text[i + draw(st.integers(1, 200)):]
    elif how == "insert":
        i = draw(st.integers(0, len(text)))
        text = text[:i] + draw(st.text(st.sampled_from("[]{}=\"',.#\n\\ 0123456789abcxyz_-"), max_size=30)) + text[i:]
    elif how == "dup":
        lines = text.splitlines(keepends=True)
        i = draw(st.integers(0, len(lines) - 1))
        text = "".join(lines[:i + 1] + [lines[i]] + lines[i + 1:])
    elif how == "unknown":
        key = draw(st.sampled_from(["colour", "max", "min_degs", "mass_deg", "maximum", "n_arm", "spinn", "massa"]))
        header = draw(st.sampled_from(["", "[body]\n", "[arm]\n", "[arm.alpha]\n", "[arm.rotor]\n", "[aero]\n"]))
        text = text + f"\n{header}{key} = 1\n"
    elif how == "deep":
        depth = draw(st.integers(5, 3000))
        text = text + "\n[extra]\nx = " + "[" * depth + "1" + "]" * depth + "\n"
    elif how == "truncate":
        text = text[:draw(st.integers(0, len(text)))]
    elif how == "radian_key":
        text = text.replace("max_deg = 180.0", f"max = {draw(st.sampled_from(['3.14', '180', '1e9']))}", 1)
    data = text.encode()
    if how == "bytes":
        i = draw(st.integers(0, len(data)))
        data = data[:i] + draw(st.binary(min_size=1, max_size=8)) + data[i:]
    return data


@seed(SEED)
@FUZZ
@given(data=damaged_toml())
def test_fuzz_vehicle_files(tmp_path_factory, data):
    f = tmp_path_factory.mktemp("fuzz") / "v.toml"
    f.write_bytes(data)
    check_vehicle(lambda: tc.Vehicle.from_toml(f), "vehicle file")


# ---- vehicle descriptions as data ---------------------------------------------------------
ABSURD = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e200, -1e200, 9e18, 1e-300, 0.0, -1.0, 10**30, -(10**30), 2**63]),
    st.integers(), st.booleans(), st.text(max_size=20),
    st.lists(st.floats(-1e3, 1e3), max_size=5),
    st.just([[0.0] * 3] * 3), st.just(list(range(100_000))),
    st.recursive(st.integers(0, 3), lambda c: st.lists(c, max_size=2), max_leaves=50),
    st.dictionaries(st.sampled_from(["a", "mass", "k", "min_deg"]), st.integers(), max_size=3),
)


def _paths(d, prefix=()):
    for k, v in d.items():
        yield prefix + (k,)
        if isinstance(v, dict):
            yield from _paths(v, prefix + (k,))


@st.composite
def damaged_dict(draw) -> dict:
    d = tomllib.loads(PRESETS[draw(st.sampled_from(sorted(PRESETS)))])
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_paths(d))
        path = draw(st.sampled_from(paths))
        t = d
        for p in path[:-1]:
            t = t[p]
        how = draw(st.sampled_from(["set", "set", "scale", "drop", "unknown", "nest"]))
        if how == "set":
            t[path[-1]] = draw(ABSURD)
        elif how == "scale" and isinstance(t[path[-1]], float):
            t[path[-1]] *= draw(st.sampled_from([1e-12, 1e-3, 0.5, 2.0, 1e3, 1e12, -1.0]))
        elif how == "drop":
            del t[path[-1]]
        elif how == "unknown":
            t[draw(st.sampled_from(["extra", "Mass", "max", "azimuth", "note"]))] = draw(ABSURD)
        elif how == "nest":
            x = 1.0
            for _ in range(draw(st.integers(2, 50))):
                x = {"a": x}
            t[path[-1]] = x
    return d


@seed(SEED)
@FUZZ
@given(d=damaged_dict())
def test_fuzz_vehicle_dicts(d):
    check_vehicle(lambda: tc.Vehicle.from_dict(copy.deepcopy(d), origin="fuzz"), "vehicle table")


# ---- aero table files: hostile CSV ----------------------------------------------------------
TABLE = resources.files("tiltcopter").joinpath("data").joinpath("hull-drag.csv").read_text()


@st.composite
def damaged_table(draw) -> bytes:
    lines = TABLE.splitlines()
    how = draw(st.sampled_from(["cell", "cell", "drop", "dup", "header", "bytes", "truncate", "wide", "grid"]))
    body = [i for i, ln in enumerate(lines) if ln and not ln.startswith("#")]
    i = draw(st.sampled_from(body))
    if how == "cell":
        cells = lines[i].split(",")
        cells[draw(st.integers(0, len(cells) - 1))] = draw(st.sampled_from(
            ["nan", "inf", "-inf", "", "x", "1e400", "0x10", "1,2", "root:x:0:0", "1e308", "--1"]))
        lines[i] = ",".join(cells)
    elif how == "drop":
        del lines[i]
    elif how == "dup":
        lines.insert(i, lines[i])
    elif how == "header":
        lines[body[0]] = draw(st.sampled_from(["u,v,w,Fx,Fy,Fz,Mx,My", "u,v,w,dx,dx,Fx,Fy,Fz,Mx,My,Mz",
                                               "u,v,w,SECRET,Fx,Fy,Fz,Mx,My,Mz", "", "Fx,Fy,Fz,Mx,My,Mz,u,v,w"]))
    elif how == "truncate":
        lines = lines[:draw(st.integers(0, len(lines)))]
    elif how == "wide":
        lines[i] = lines[i] + ",0" * draw(st.integers(1, 3))
    elif how == "grid":                          # unique values on every axis: a grid far too big to fill
        lines = lines[:body[0] + 1] + [f"{k},{k + 0.5},{k + 0.25},0,0,0,0,0,0" for k in range(draw(st.integers(2, 400)))]
    data = "\n".join(lines).encode()
    if how == "bytes":
        k = draw(st.integers(0, len(data)))
        data = data[:k] + draw(st.binary(min_size=1, max_size=6)) + data[k:]
    return data


@seed(SEED)
@settings(FUZZ, max_examples=120)
@given(data=damaged_table())
def test_fuzz_aero_tables(tmp_path_factory, data):
    from tiltcopter.plant.aero import interpolate_table, load_aero_table

    f = tmp_path_factory.mktemp("table") / "t.csv"
    f.write_bytes(data)
    with time_limit():
        try:
            table = load_aero_table(str(f))
        except InputError as e:
            assert "\n" not in str(e) and "root:" not in str(e) and "SECRET" not in str(e)
            COUNTS["aero table: refused cleanly"] += 1
            return
    out = interpolate_table(table, np.array([[0.3, -2.0, 50.0], [0.0, 0.0, 0.0]]))
    assert np.isfinite(out).all()
    COUNTS["aero table: accepted, finite"] += 1


# ---- plausible vehicles: accepted ones must fly without NaN -------------------------------
@st.composite
def plausible_changes(draw) -> dict:
    factor = st.sampled_from([0.2, 0.5, 0.9, 1.1, 2.0, 5.0])
    changes = {}
    for key in draw(st.lists(st.sampled_from(["body__mass", "arms__rotor__k", "arms__rotor__b", "arms__rotor__max_speed",
                                              "arms__L", "gravity", "arms__rotor__inertia", "body__inertia"]),
                             min_size=1, max_size=4, unique=True)):
        changes[key] = draw(factor)
    return changes


def _scaled(v: tc.Vehicle, changes: dict) -> dict:
    """``replace`` arguments: each named field of ``v`` (of its first arm for ``arms__``) times its factor."""
    out = {}
    for key, f in changes.items():
        cur = v
        for p in key.split("__"):
            cur = cur.arms[0] if p == "arms" else getattr(cur, p)
        out[key] = tuple(map(tuple, np.multiply(cur, f).tolist())) if key == "body__inertia" else (
            tuple(np.multiply(cur, f).tolist()) if isinstance(cur, tuple) else cur * f)
    return out


@seed(SEED)
@settings(FUZZ, max_examples=60)
@given(preset=st.sampled_from(["double-tilt", "hummingbird", "crazyflie", "traditional"]), changes=plausible_changes())
def test_fuzz_plausible_vehicles_fly_without_nan(preset, changes):
    v = tc.Vehicle.from_preset(preset)
    check_vehicle(lambda: v.replace(**_scaled(v, changes)), "scaled preset")


PREFIX = {"Vehicle": "", "Body": "body__", "Arm": "arms__", "Joint": "arms__alpha__", "Servo": "arms__alpha__servo__",
          "Rotor": "arms__rotor__", "DCMotor": "arms__rotor__motor__", "Aero": "aero__", "IMU": "sensors__imu__",
          "PoseSensor": "sensors__pose__"}
VECTORS = {"size", "azimuth", "rotation_rpy", "offset", "L", "l", "linear_drag"}


@st.composite
def at_the_limits(draw) -> dict:
    """One to three fields of the double-tilt preset set to a bound of their plausibility range."""
    from tiltcopter.vehicle import LIMITS

    # a moving part at a bound outweighs the body or its inertia, which the vehicle refuses (test_moving_mass)
    keys = [k for k in LIMITS if k[0] not in ("SpeedLag", "MovingPart") and k[1] != "azimuth"]
    changes = {}
    for model, field in draw(st.lists(st.sampled_from(keys), min_size=1, max_size=3, unique=True)):
        lo, hi, _ = LIMITS[(model, field)]
        x = draw(st.sampled_from([lo, hi, lo + 0.01 * (hi - lo)]))
        if field == "inertia":
            x = tuple(tuple(x if i == j else 0.0 for j in range(3)) for i in range(3))
        elif field in VECTORS:
            x = (x,) * 3
        changes[PREFIX[model] + field] = x
    return changes


@seed(SEED)
@settings(FUZZ, max_examples=80)
@given(changes=at_the_limits())
def test_fuzz_vehicles_at_the_limits_fly_without_nan(changes):
    v = tc.Vehicle.from_preset("double-tilt")
    check_vehicle(lambda: v.replace(**changes), "preset at its limits")


# ---- command lines ------------------------------------------------------------------------
class Computed(BaseException):
    """The command line was accepted and would fly the manoeuvre (stopped here: the fuzz tests parsing)."""


NUMBERS = st.sampled_from(["nan", "inf", "-inf", "1e999", "-1e999", "1e-9", "0", "-0", "1e308", "-5", "5", "45", "90",
                           "91", "-90", "360", "1000", "abc", "", "0x10", "1_0", "½", "--", "-1e-320"])
TEXT = st.one_of(NUMBERS, st.text(max_size=12),
                 st.sampled_from(["/dev/zero", "/proc/self/environ", "/etc/passwd", "/", "/nonexistent/x.toml",
                                  "paper", "tuned:bogus", "tuned:constrained", "double-tilt", "nope"]))
OPTIONS = ["--roll-deg", "--pitch-deg", "--yaw-deg", "--step-deg", "--max-deg", "--max", "--seed", "--setup",
           "--setups", "--allocator", "--preset", "--toml", "--width", "--height", "--roll-min-deg", "--roll-max-deg",
           "--roll-step-deg", "--presets", "--chunk-size", "--no-noise", "--out", "--bogus", "-x", "--help"]


@st.composite
def command_line(draw) -> list[str]:
    argv = [draw(st.sampled_from(["run", "sweep", "trim", "passage", "efficiency", "presets", "trim", "passage",
                                  "bogus", "", "-h"]))]
    for _ in range(draw(st.integers(0, 4))):
        argv.append(draw(st.sampled_from(OPTIONS)))
        if draw(st.booleans()):
            argv.append(draw(TEXT))
    return argv


@seed(SEED)
@settings(FUZZ, max_examples=220)
@given(argv=command_line())
def test_fuzz_command_lines(argv, tmp_path_factory, monkeypatch):
    def computed(*a, **k):
        raise Computed
    out = tmp_path_factory.mktemp("cli")
    monkeypatch.setattr(sweep_mod, "roll_sweep", computed)
    monkeypatch.setattr(sweep_mod, "roll_sweep_to_file", computed)
    monkeypatch.chdir(out)                       # a default --out lands in the case's own folder
    err, std = io.StringIO(), io.StringIO()
    with time_limit(), contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
        try:
            code = main(argv)
        except Computed:
            COUNTS["command line: accepted (would fly)"] += 1
            return
    e = err.getvalue()
    assert "Traceback" not in e and code in (0, 1, 2), (argv, code, e)
    if code == 2:
        assert e.count("\n") == 1 and e.startswith("tiltcopter"), (argv, e)
        COUNTS["command line: refused cleanly"] += 1
    else:
        COUNTS[f"command line: answered (exit {code})"] += 1


# ---- the public API with bad arguments ----------------------------------------------------
V4 = tc.Vehicle.from_preset("double-tilt")
ARG = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6), st.text(max_size=5), st.booleans(),
    st.none(), st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=6),
    st.sampled_from([np.zeros(3), np.zeros(4), np.full(4, np.nan), np.zeros((2, 4)), np.zeros((2, 3)),
                     np.ones(13), np.r_[0, 0, 1, 0, 0, 0, 1, np.zeros(6)], np.zeros(7), np.zeros(19)]),
)


@st.composite
def api_call(draw):
    which = draw(st.sampled_from(["rotor_wrench", "trim", "simulate", "manoeuvre", "sample", "passage", "efficiency",
                                  "integrate"]))
    if which == "passage":
        return which, lambda a=draw(ARG), w=draw(ARG), h=draw(ARG): tunnel_clearance(V4, a, a, w, h)
    if which == "efficiency":
        return which, lambda r=draw(ARG), p=draw(ARG): hover_cost([V4], r, p)
    if which == "integrate":
        return which, lambda x0=draw(ARG), t=draw(ARG), w=draw(ARG): tc.integrate(
            V4, x0, t, 0.01, tc.RotorInputs(np.full(4, np.pi / 2), np.full(4, np.pi / 2), w))
    if which == "rotor_wrench":
        return which, lambda a=draw(ARG), b=draw(ARG), w=draw(ARG): tc.rotor_wrench(V4, a, b, w)
    if which == "trim":
        return which, lambda r=draw(ARG), p=draw(ARG): tc.trim(V4, r, p, 0.0)
    if which == "manoeuvre":
        kw = {k: draw(ARG) for k in draw(st.lists(st.sampled_from(
            ["roll_time", "hold_time", "move_time", "settle_time", "distance", "heading", "start_W"]), max_size=3))}
        return which, lambda r=draw(ARG): PaperManoeuvre(r, **kw)
    if which == "sample":
        return which, lambda dt=draw(ARG): PaperManoeuvre(0.3, move_time=0.1, settle_time=0.1).sample(dt)
    kw = {k: draw(ARG) for k in draw(st.lists(st.sampled_from(
        ["dt", "x0", "reference", "reference_times", "bound", "max_speed", "max_rate", "ground_z", "log_rate",
         "seeds", "noise"]), max_size=3, unique=True))}
    return which, lambda t=draw(st.one_of(st.just(0.02), ARG)): tc.simulate(V4, t, **kw)


@seed(SEED)
@settings(FUZZ, max_examples=240)
@given(call=api_call())
def test_fuzz_public_api(call):
    name, f = call
    with time_limit():
        try:
            out = f()
        except InputError as e:
            assert str(e) and "\n" not in str(e)
            COUNTS[f"api {name}: refused cleanly"] += 1
            return
    if name == "simulate":
        alive = out.t < out.exit_time[0] - 1e-12 if out.status[0] != ExitStatus.FINISHED else out.t <= out.exit_time[0]
        assert out.status[0] != ExitStatus.NON_FINITE and np.isfinite(out.state[0, alive]).all()
    elif name == "rotor_wrench":
        assert all(np.isfinite(x).all() for x in out)
    COUNTS[f"api {name}: accepted"] += 1


# ---- the lower-level public API (plant, control, model) with bad arguments ---------------
def _lower_level_calls():
    """Every checked public function of ``plant``, ``control`` and ``model`` with arguments it
    accepts: ``name -> (function, {argument: value})``; the fuzz spoils one or two of them."""
    from tiltcopter import control as C, model as M, plant as P
    from tiltcopter.control.controller import ControllerState
    z = np.zeros(4)
    half = np.full(4, np.pi / 2)
    w = np.full(4, 400.0)
    x = np.r_[0, 0, 1, 0, 0, 0, 1, np.zeros(6)]
    q = np.array([0.0, 0.0, 0.0, 1.0])
    sp, mp = P.servo_params(V4, "alpha"), P.motor_params(V4)
    imu, pose = P.imu_params(V4), P.pose_params(V4)
    wf = P.wind_filter(P.Wind(turbulence="dryden", w20=5.0), 0.01)
    table = P.hull_drag_table((0.3, 0.3, 0.1), np.linspace(-5, 5, 5))
    ctrl = C.Controller(V4)
    ref = C.Reference()
    cs = ctrl.initial_state(x, ref)
    alloc = C.make_allocator(V4)
    J = V4.arrays.J
    calls = {
        "arm_rotation": (M.arm_rotation, dict(vehicle=V4)),
        "rotor_rotation_in_arm": (M.rotor_rotation_in_arm, dict(alpha=half, beta=half)),
        "rotor_rotation": (M.rotor_rotation, dict(vehicle=V4, alpha=half, beta=half)),
        "rotor_position": (M.rotor_position, dict(vehicle=V4, alpha=half, beta=half)),
        "thrust_direction": (M.thrust_direction, dict(vehicle=V4, alpha=half, beta=half)),
        "rotor_forces": (M.rotor_forces, dict(vehicle=V4, alpha=half, beta=half, omega=w)),
        "rotor_moments": (M.rotor_moments, dict(vehicle=V4, alpha=half, beta=half, omega=w, omega_dot=z,
                                                omega_B=np.zeros(3), gyroscopic=True)),
        "state_derivative": (M.state_derivative, dict(x=x, F_B=np.zeros(3), M_B=np.zeros(3), mass=1.0, J=J,
                                                      J_inv=np.linalg.inv(J), gravity=9.81)),
        "servo_params": (P.servo_params, dict(vehicle=V4, joint="beta")),
        "servo_derivative": (P.servo_derivative, dict(theta=half, theta_dot=z, command=half, params=sp)),
        "servo_project": (P.servo_project, dict(theta=half, theta_dot=z, command=half, params=sp)),
        "servo_acceleration": (P.servo_acceleration, dict(theta=half, theta_dot=z, command=half, params=sp)),
        "servo_reaction_torque": (P.servo_reaction_torque, dict(R_BA=V4.arrays.R_BA, alpha=half, alpha_ddot=z,
                                                                beta_ddot=z, inertia_alpha=z, inertia_beta=z)),
        "bandwidth_ratio": (P.bandwidth_ratio, dict(zeta=0.7)),
        "motor_params": (P.motor_params, dict(vehicle=V4)),
        "propeller_load": (P.propeller_load, dict(omega=w, b=1e-7)),
        "friction_torque": (P.friction_torque, dict(omega=w, params=mp)),
        "esc_voltage": (P.esc_voltage, dict(voltage=np.full(4, 5.0), params=mp, enabled=True)),
        "quasi_static_current": (P.quasi_static_current, dict(omega=w, voltage=np.full(4, 5.0), params=mp)),
        "motor_derivative": (P.motor_derivative, dict(omega=w, current=z, voltage=np.full(4, 5.0), load=z, params=mp)),
        "speed_derivative": (P.speed_derivative, dict(omega=w, voltage=np.full(4, 5.0), load=z, params=mp)),
        "reference_limits": (P.reference_limits, dict(omega_ref=w, params=mp)),
        "speed_lag_derivative": (P.speed_lag_derivative, dict(omega=w, omega_ref=w, params=mp)),
        "motor_project": (P.motor_project, dict(omega=w, current=z, voltage=z, omega_ref=w, params=mp)),
        "steady_state_voltage": (P.steady_state_voltage, dict(omega=w, params=mp)),
        "speed_time_constant": (P.speed_time_constant, dict(omega0=w, params=mp)),
        "electrical_time_constant": (P.electrical_time_constant, dict(params=mp)),
        "electrical_power": (P.electrical_power, dict(voltage=z, current=z)),
        "supply_current": (P.supply_current, dict(voltage=z, current=z, params=mp)),
        "check_step": (P.check_step, dict(params=mp, dt=1e-3)),
        "speed_to_voltage": (P.speed_to_voltage, dict(omega_ref=w, omega_meas=w, params=mp)),
        "aero_params": (P.aero_params, dict(vehicle=V4)),
        "airspeed_B": (P.airspeed_B, dict(v_B=np.ones(3), q_WB=q, wind_W=np.zeros(3))),
        "interpolate_table": (P.interpolate_table, dict(table=table, v_air_B=np.ones(3))),
        "linear_drag": (P.linear_drag, dict(v_air_B=np.ones(3), D=0.4)),
        "aero_wrench": (P.aero_wrench, dict(v_air_B=np.ones(3), params=P.aero_params(V4))),
        "hull_drag_table": (P.hull_drag_table, dict(size=(0.3, 0.3, 0.1), nodes=np.linspace(-5, 5, 3))),
        "dryden_low_altitude": (P.dryden_low_altitude, dict(altitude=10.0, w20=5.0)),
        "wind_filter": (P.wind_filter, dict(wind=P.Wind(turbulence="dryden", w20=5.0), dt=0.01)),
        "wind_initial_state": (P.wind_initial_state, dict(filt=wf, normals=np.zeros(5))),
        "wind_step": (P.wind_step, dict(x=np.zeros(5), normals=np.zeros(5), filt=wf)),
        "wind_velocity_W": (P.wind_velocity_W, dict(x=np.zeros(5), filt=wf, t=0.5)),
        "vehicle_rng": (P.vehicle_rng, dict(seed=1, stream=0)),
        "vehicle_rngs": (P.vehicle_rngs, dict(seeds=[1, 2], stream=0)),
        "draw_normals": (P.draw_normals, dict(rngs=P.vehicle_rngs([1, 2], 0), shape=(3,))),
        "write_aero_table": (lambda path, table, comment: P.write_aero_table(
            AERO_OUT / path if isinstance(path, str) else path, table, comment),
                             dict(path="t.csv", table=table, comment="fuzz")),
        "imu_params": (P.imu_params, dict(vehicle=V4)),
        "specific_force": (P.specific_force, dict(x=x, x_dot=np.zeros(13), gravity=9.81)),
        "bias_step": (P.bias_step, dict(bias=np.zeros(3), normals=np.zeros(3), random_walk=1e-3, tau=np.inf, dt=1e-3)),
        "imu_initial_bias": (P.imu_initial_bias, dict(normals=np.zeros(6), params=imu)),
        "imu_measure": (P.imu_measure, dict(omega_B=np.zeros(3), f_B=np.zeros(3), bias_g=np.zeros(3),
                                            bias_a=np.zeros(3), normals=np.zeros(12), params=imu)),
        "sample_imu": (P.sample_imu, dict(t=np.linspace(0, 0.01, 3), x=np.tile(x, (3, 1)), x_dot=np.zeros((3, 13)),
                                          params=imu, rng=1, gravity=9.81)),
        "pose_params": (P.pose_params, dict(vehicle=V4)),
        "rotvec_to_quat": (P.rotvec_to_quat, dict(r=np.zeros(3))),
        "pose_measure": (P.pose_measure, dict(p_W=np.zeros(3), q_WB=q, normals=np.zeros(6), params=pose)),
        "sample_pose": (P.sample_pose, dict(t=np.linspace(0, 0.02, 3), x=np.tile(x, (3, 1)), params=pose, rng=1)),
        "run_component": (P.run_component, dict(derivative=lambda x, u: -x, project=None, x0=np.ones(2),
                                                inputs=np.zeros(2), t_final=0.01, dt=0.005)),
        "simulate_servo": (P.simulate_servo, dict(params=sp, command=half, t_final=0.01, dt=0.005)),
        "simulate_motor": (P.simulate_motor, dict(params=mp, inputs=np.full(4, 5.0), t_final=0.002, dt=1e-4)),
        "ServoParams.make": (P.ServoParams.make, dict(kind=1, cutoff_hz=5.0, theta_min=0.0, theta_max=3.0)),
        "make_allocator": (C.make_allocator, dict(vehicle=V4, period=0.004)),
        "allocate": (alloc.allocate, dict(F_B=np.array([0, 0, 10.0]), M_B=np.zeros(3), alpha=half, beta=half)),
        "initial_state": (C.initial_state, dict(e0=np.zeros(6))),
        "pid_step": (C.pid_step, dict(state=np.zeros(18), e=np.zeros(6), dt=0.004, kp=np.ones(6), ki=np.ones(6),
                                      kd=np.ones(6), tau=np.full(6, 0.01), i_max=np.full(6, np.inf))),
        "attitude_error": (C.attitude_error, dict(q_WB=q, q_ref_WB=q)),
        "Controller.errors": (ctrl.errors, dict(x=x, reference=ref)),
        "Controller.initial_state": (ctrl.initial_state, dict(x=x, reference=ref, alpha=half, beta=half, omega=w)),
        "Controller.wrench": (ctrl.wrench, dict(state=cs, x=x, reference=ref)),
        "Controller.step": (ctrl.step, dict(state=cs, x=x, reference=ref, specific_force=np.zeros(3))),
        "Controller.step (reference)": (lambda p_W, q_WB: ctrl.step(cs, x, C.Reference(p_W, q_WB)),
                                        dict(p_W=np.zeros(3), q_WB=q)),
        "ControllerState": (lambda pid: ctrl.step(ControllerState(pid, half, half, w), x, ref), dict(pid=np.zeros(18))),
    }
    assert len(calls) >= 60
    return calls


AERO_OUT = __import__("pathlib").Path(__import__("tempfile").mkdtemp(prefix="tiltcopter-fuzz-"))
LOWER = _lower_level_calls()


@st.composite
def bad_array(draw):
    """A damaged version of a good array: a NaN or inf put in, a wrong shape, a huge value, text."""
    base = np.asarray(draw(st.sampled_from([np.zeros(3), np.full(4, np.pi / 2), np.zeros(6), np.zeros(13),
                                            np.zeros((2, 4)), np.zeros(18), np.zeros(5)])), dtype=float)
    how = draw(st.sampled_from(["nan", "inf", "huge", "reshape", "extra axis", "empty", "text", "object"]))
    a = base.copy()
    if how in ("nan", "inf", "huge") and a.size:
        a.flat[draw(st.integers(0, a.size - 1))] = {"nan": np.nan, "inf": -np.inf, "huge": 1e300}[how]
    elif how == "reshape":
        a = np.zeros(draw(st.integers(0, 20)))
    elif how == "extra axis":
        a = a[None, None]
    elif how == "empty":
        a = np.zeros((0,) + a.shape)
    elif how == "text":
        return a.astype(str)
    elif how == "object":
        return [a.tolist(), [1.0]]
    return a


@seed(SEED)
@settings(FUZZ, max_examples=260)
@given(data=st.data())
def test_fuzz_lower_level_api(data):
    """Plant, control and model functions given one or two spoilt arguments end in an ``InputError``
    that names one of them, or are accepted; never a foreign exception."""
    name = data.draw(st.sampled_from(sorted(LOWER)), label="function")
    f, good = LOWER[name]
    spoilt = data.draw(st.lists(st.sampled_from(sorted(good)), min_size=1, max_size=2, unique=True), label="spoilt")
    kwargs = dict(good)
    for k in spoilt:
        # a long but valid run time is no bad input, only a slow one: t_final is spoilt, not stretched
        bad = ARG.filter(lambda t: not (isinstance(t, (int, float)) and t > 0.1)) if k == "t_final" else ARG
        kwargs[k] = data.draw(st.one_of(bad, bad_array()), label=k)
    with time_limit():
        try:
            f(**kwargs)
        except InputError as e:
            msg = str(e)
            assert msg and "\n" not in msg
            assert any(k in msg for k in spoilt), (name, spoilt, msg)
            COUNTS[f"lower api {name}: refused cleanly"] += 1
            return
    COUNTS[f"lower api {name}: accepted"] += 1


def test_fuzz_counts():
    """Runs last (definition order): at least 500 fuzzed cases, each with a clean outcome."""
    total = sum(COUNTS.values())
    print(f"\nfuzz cases: {total}")
    for k in sorted(COUNTS):
        print(f"  {COUNTS[k]:5d}  {k}")
    assert total >= 500
    assert COUNTS["vehicle file: refused cleanly"] > 50 and COUNTS["command line: refused cleanly"] > 50
