"""``extends`` of the user's own files: a vehicle or scenario file extends another file, resolved
beside the file that names it, or a shipped preset; cycles and long chains are refused."""

import pytest

import tiltcopter as tc
from tiltcopter import scenariofile as sf
from tiltcopter.errors import DescriptionError, InputError
from tiltcopter.files import MAX_EXTENDS


def test_vehicle_extends_a_file_beside_it_not_in_the_working_folder(tmp_path, monkeypatch):
    base, top, elsewhere = tmp_path / "base", tmp_path / "top", tmp_path / "elsewhere"
    for d in (base, top, elsewhere):
        d.mkdir()
    (base / "frame.toml").write_text('extends = "double-tilt"\nname = "frame"\n[body]\nmass = 1.3\n')
    (top / "mine.toml").write_text('extends = "../base/frame.toml"\nname = "mine"\n[arm.alpha]\nmax_deg = 170.0\n')
    (elsewhere / "frame.toml").write_text('extends = "traditional"\n')
    monkeypatch.chdir(elsewhere)
    v = tc.Vehicle.from_toml(top / "mine.toml")
    preset = tc.Vehicle.from_preset("double-tilt")
    assert (v.name, v.mass, v.architecture) == ("mine", 1.3, "double-tilt")
    assert v.arms[0].alpha.max == pytest.approx(170.0 * 3.141592653589793 / 180)
    assert v.arms[0].rotor == preset.arms[0].rotor


def test_a_base_files_table_resolves_beside_the_base(tmp_path, monkeypatch):
    from importlib import resources

    base, top = tmp_path / "base", tmp_path / "top"
    base.mkdir(), top.mkdir()
    (base / "drag.csv").write_text(resources.files("tiltcopter").joinpath("data/hull-drag.csv").read_text())
    (base / "b.toml").write_text('extends = "double-tilt"\n[aero]\nmodel = "table"\ntable = "drag.csv"\n')
    (top / "t.toml").write_text('extends = "../base/b.toml"\n')
    monkeypatch.chdir(top)
    from pathlib import Path

    assert Path(tc.Vehicle.from_toml(top / "t.toml").aero.table).resolve() == (base / "drag.csv").resolve()


def test_cycles_and_long_chains_are_refused(tmp_path):
    (tmp_path / "a.toml").write_text('extends = "b.toml"\n')
    (tmp_path / "b.toml").write_text('extends = "a.toml"\n')
    with pytest.raises(DescriptionError, match="makes a cycle"):
        tc.Vehicle.from_toml(tmp_path / "a.toml")
    (tmp_path / "self.toml").write_text('extends = "./self.toml"\n')
    with pytest.raises(DescriptionError, match="makes a cycle"):
        tc.Vehicle.from_toml(tmp_path / "self.toml")
    for i in range(MAX_EXTENDS + 2):
        (tmp_path / f"c{i}.toml").write_text(f'extends = "c{i + 1}.toml"\n' if i <= MAX_EXTENDS else
                                             'extends = "double-tilt"\n')
    with pytest.raises(DescriptionError, match=f"longer than {MAX_EXTENDS} files"):
        tc.Vehicle.from_toml(tmp_path / "c0.toml")
    assert tc.Vehicle.from_toml(tmp_path / f"c{3}.toml").architecture == "double-tilt"   # a shorter chain


def test_extends_reads_only_toml_files_and_names_a_missing_one(tmp_path):
    (tmp_path / "secret.txt").write_text("TOPSECRET")
    (tmp_path / "v.toml").write_text('extends = "secret.txt/../secret.txt"\n')
    with pytest.raises(DescriptionError) as e:
        tc.Vehicle.from_toml(tmp_path / "v.toml")
    assert "TOPSECRET" not in str(e.value)
    (tmp_path / "w.toml").write_text('extends = "missing.toml"\n')
    with pytest.raises(DescriptionError, match="missing.toml: no such file"):
        tc.Vehicle.from_toml(tmp_path / "w.toml")


def test_scenario_extends_a_scenario_and_its_vehicle_file_stays_beside_the_base(tmp_path, monkeypatch):
    base, top = tmp_path / "base", tmp_path / "top"
    base.mkdir(), top.mkdir()
    (base / "heavy.toml").write_text('extends = "double-tilt"\n[body]\nmass = 1.25\n')
    (base / "s.toml").write_text('seed = 7\n[vehicle]\nfile = "heavy.toml"\n[reference]\nkind = "paper"\n'
                                 'roll_deg = 30.0\n')
    (top / "t.toml").write_text('extends = "../base/s.toml"\n[reference]\nkind = "paper"\nroll_deg = -20.0\n')
    monkeypatch.chdir(tmp_path)
    sc = sf.load_scenario(top / "t.toml")
    assert (sc.seed, sc.reference.roll_deg, sc.reference.roll_time) == (7, -20.0, 2.0)
    assert sf.build_vehicle(sc).mass == 1.25
    (top / "loop.toml").write_text('extends = "loop.toml"\n')
    with pytest.raises(InputError, match="makes a cycle"):
        sf.load_scenario(top / "loop.toml")
