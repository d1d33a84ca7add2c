"""One error path: bad input ends in the project's errors; the CLI answers on one line, exit 2, naming the
option or file, the field, the value and what was expected; limits are documented and enforced."""

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

import tiltcopter as tc
from tiltcopter import cli
from tiltcopter.cli import main
from tiltcopter.vehicle import LIMITS

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("argv, words", [
    (["run", "--roll-deg", "nan"], ["--roll-deg", "'nan'", "-90 to 90 deg"]),
    (["run", "--roll-deg", "120"], ["--roll-deg", "'120'", "-90 to 90 deg"]),
    (["sweep", "--max", "10"], ["unrecognized", "--max"]),                     # no abbreviation of --max-deg
    (["sweep", "--step-deg", "1e-12"], ["--step-deg", "'1e-12'"]),
    (["sweep", "--step-deg", "0.05"], ["3601 set-points", "at most 1000"]),
    (["sweep", "--setups", "tuned:bogus"], ["--setups", "'tuned:bogus'", "paper, paper-level-mixer, tuned"]),
    (["run", "--allocator", "bogus"], ["--allocator", "'bogus'", "exact", "constrained"]),
    (["run", "--setup", "nope"], ["--setup", "'nope'", "paper-level-mixer"]),
    (["trim", "--preset", "nope"], ["unknown preset 'nope'", "double-tilt", "crazyflie"]),
    (["trim", "--toml", "/dev/zero"], ["/dev/zero", "not a regular file"]),
    (["trim", "--toml", "/nonexistent.toml"], ["/nonexistent.toml", "no such file"]),
    (["passage", "--width", "-1", "--height", "1"], ["--width", "'-1'"]),
    (["efficiency", "--roll-step-deg", "0.1"], ["601 rolls", "at most 181"]),
    (["run", "--seed", "-3"], ["--seed", "-3"]),
    (["sweep", "--setups", "tuned", "tuned:exact"], ["--setups", "twice"]),
    (["sweep", "--max-deg", "-10"], ["--max-deg", "'-10'", "0 to 90 deg"]),
    (["efficiency", "--roll-min-deg", "60", "--roll-max-deg", "0"], ["--roll-min-deg 60", "above", "--roll-max-deg 0"]),
    (["bogus"], ["invalid choice", "'bogus'", "run", "sweep"]),
])
def test_bad_command_lines_refused_on_one_line(argv, words, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("tiltcopter") and "Traceback" not in err
    for w in words:
        assert w in err, (w, err)


def _file(tmp_path, body):
    f = tmp_path / "v.toml"
    f.write_text('extends = "double-tilt"\n' + body)
    return str(f)


@pytest.mark.parametrize("body, words", [
    ("[body]\nmass = 1e200\n", ["body.mass", "1e+200 kg", "plausible range [0.001 kg, 1000 kg]"]),
    ("[arm]\nL = [9e18, 0.0, 0.0]\n", ["arms.*.L", "9e+18 m", "[-10 m, 10 m]"]),
    ("[arm.alpha]\nmax_deg = 800.0\n", ["arms.*.alpha.max_deg", "800 deg", "[-720 deg, 720 deg]"]),
    ("[arm]\nazimuth_deg = 400.0\n", ["arms.*.azimuth_deg", "400 deg", "[-360 deg, 360 deg]"]),
    ("[arm.alpha]\nmin_deg = 100.0\nmax_deg = 20.0\n", ["min_deg=100 deg must be below max_deg=20 deg"]),
    ("[arm.alpha]\nmax = 3.0\n", ["arm.alpha.max", "write max_deg"]),
    ("[body]\nmass_deg = 3.0\n", ["mass_deg", "only angles"]),
    ("[arm.rotor]\nk = 0.0\n", ["arms.*.rotor.k", "greater than 0", "got 0.0"]),
    ("[arm.rotor]\nk = nan\n", ["arms.*.rotor.k", "finite"]),
    ("n_arms = 12\nspin = [1, -1, 1, -1, 1, -1, 1, -1, 1, -1, 1, -1]\n", ["n_arms", "1 to 8", "12"]),
    ('name = "a\\u001b[31m"\n', ["name", "control character"]),
    ("[arm.rotor]\nk = 8e-6\nmaxspeed = 900.0\n", ["arms.*.rotor.maxspeed", "unknown key (did you mean max_speed?)"]),
    ("[arm.alpha]\nmaximum_deg = 90.0\n", ["maximum_deg", "only angles"]),
    ("[body]\nmas = 1.0\n", ["body.mas", "unknown key (did you mean mass?)"]),
    ("[body]\ninertia = [[1e-300, 0.0, 0.0], [0.0, 1e-300, 0.0], [0.0, 0.0, 1e-300]]\n",
     ["body.inertia", "smallest principal moment 1e-300 kg m^2", "1e-09 kg m^2"]),
    ('[body]\nmass = "2.0"\n', ["body.mass", "expected a number, got '2.0'"]),    # no lax reading of text
    ("[body]\nmass = true\n", ["body.mass", "expected a number, got True"]),
    ("spin = [true, -1, 1, -1]\n", ["arms.0.rotor.spin", "expected a number"]),
])
def test_bad_vehicle_files_refused_naming_file_field_value(tmp_path, body, words, capsys):
    path = _file(tmp_path, body)
    assert main(["trim", "--toml", path]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and path in err
    for w in words:
        assert w in err, (w, err)


def test_broken_pipe_ends_quietly(capsys, monkeypatch):
    class Closed:
        def write(self, s):
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self):
            raise BrokenPipeError(32, "Broken pipe")
    monkeypatch.setattr(sys, "stdout", Closed())
    assert main(["presets"]) == 1
    assert capsys.readouterr().err == ""
    # and for real: the reader goes away before the command prints
    p = subprocess.Popen([sys.executable, "-m", "tiltcopter", "trim", "--roll-deg", "30"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, env={"PYTHONPATH": str(ROOT / "src"), "PATH": "/usr/bin:/bin"})
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 1 and err == ""


def test_internal_errors_and_interrupts_are_one_line(capsys, monkeypatch):
    def bug(args):
        raise TypeError("unsupported operand")
    monkeypatch.setattr(cli, "_cmd_presets", bug)
    assert main(["presets"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error (TypeError: unsupported operand)" in err

    def stop(args):
        raise KeyboardInterrupt
    monkeypatch.setattr(cli, "_cmd_presets", stop)
    assert main(["presets"]) == 130
    assert capsys.readouterr().err.count("\n") == 1


def test_memory_refused_with_the_numbers():
    v = tc.Vehicle.from_preset("double-tilt")
    with pytest.raises(tc.ResourceError, match=r"needs about [\d.e+]+ GiB; this machine has [\d.]+ GiB"):
        tc.simulate([v] * 1000, 3600.0)


def test_limits_enforced_and_documented():
    readme = (ROOT / "README.md").read_text()
    rows = dict(re.findall(r"^\| `(\w+\.\w+)` \| (.+?) \|$", readme, re.M))
    assert set(rows) == {f"{m}.{f}" for m, f in LIMITS}
    v = tc.Vehicle.from_preset("double-tilt")
    for (model, field), (lo, hi, unit) in LIMITS.items():
        shown = rows[f"{model}.{field}"].split(" | ")
        num = lambda s: {"2 pi": 2 * math.pi, "-2 pi": -2 * math.pi, "4 pi": 4 * math.pi, "-4 pi": -4 * math.pi}.get(s) or float(s)  # noqa: E731
        assert (num(shown[0]), num(shown[1]), shown[2]) == pytest.approx((lo, hi, unit)) or (
            num(shown[0]) == lo and num(shown[1]) == hi and shown[2] == unit)
    # every preset sits inside; a value just past a bound is refused
    for name in tc.presets():
        tc.Vehicle.from_preset(name)
    for key, (lo, hi) in {"body__mass": (1e-3, 1000.0), "gravity": (0.1, 100.0),
                          "arms__rotor__max_speed": (1.0, 1e5)}.items():
        with pytest.raises(tc.DescriptionError, match="plausible range"):
            v.replace(**{key: hi * 1.001})
        with pytest.raises(tc.DescriptionError):
            v.replace(**{key: lo * 0.999})


def test_models_built_directly_refuse_in_the_projects_errors():
    from tiltcopter.control.config import AllocationConfig
    from tiltcopter.plant.wind import Wind

    with pytest.raises(tc.DescriptionError, match=r"^Body: mass: Input should be greater than 0 \(got -1\)$"):
        tc.Body(mass=-1, inertia=((1, 0, 0), (0, 1, 0), (0, 0, 1)), size=(1, 1, 1))
    with pytest.raises(tc.InputError, match="^Wind: turbulence: .*'dryden' \\(got 'x'\\)$"):
        Wind(turbulence="x")
    with pytest.raises(tc.InputError, match="^AllocationConfig: method"):
        AllocationConfig(method="nope")
    assert tc.Body(mass=1, inertia=((1, 0, 0), (0, 1, 0), (0, 0, 1)), size=(1, 1, 1)).mass == 1.0


@pytest.mark.parametrize("kw", [dict(noise=[]), dict(noise="no"), dict(gyroscopic=1), dict(servo_reaction=None),
                                dict(sensors="yes")])
def test_simulate_refuses_switches_that_are_not_booleans(kw):
    """A switch given as a list, string, number or None (where it has no default meaning) is
    refused on one line naming it, not taken for its truth value or crashing a cache key."""
    import tiltcopter as tc

    with pytest.raises(tc.InputError, match=f"^{next(iter(kw))} must be True or False"):
        tc.simulate(tc.Vehicle.from_preset("double-tilt"), 0.01, **kw)
