"""Files named inside a vehicle file are contained: resolved beside the file that names them, read only
as the kind they must be, and no error ever echoes their content."""

import os
import shutil
from importlib import resources

import pytest

import tiltcopter as tc
from tiltcopter.errors import DescriptionError
from tiltcopter.plant import aero

SECRET = "TOPSECRET-4f1c"


def vehicle_file(folder, table):
    f = folder / "v.toml"
    f.write_text(f'extends = "double-tilt"\n[aero]\nmodel = "table"\ntable = "{table}"\n')
    return f


def shipped(name="hull-drag.csv"):
    return resources.files("tiltcopter").joinpath("data").joinpath(name).read_text()


def test_table_resolves_beside_the_file_that_names_it(tmp_path, monkeypatch):
    a, elsewhere = tmp_path / "a", tmp_path / "elsewhere"
    a.mkdir(), elsewhere.mkdir()
    (a / "mine.csv").write_text(shipped())
    monkeypatch.chdir(elsewhere)
    vehicle_file(a, "mine.csv")
    v = tc.Vehicle.from_toml(a / "v.toml")
    assert v.aero.table == str(a / "mine.csv")
    assert aero.aero_params(v).table.values.shape[-1] == 6
    # a file of that name in the working folder is not what the vehicle file names
    (a / "mine.csv").unlink()
    (elsewhere / "mine.csv").write_text(shipped())
    with pytest.raises(DescriptionError, match="no such file in"):
        tc.Vehicle.from_toml(a / "v.toml")


def test_shipped_name_is_not_shadowed_by_the_working_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "hull-drag.csv").write_text("u,v,w,Fx,Fy,Fz,Mx,My,Mz\n" + f"{SECRET}\n")
    t = aero.load_aero_table("hull-drag.csv")
    assert t.values.shape[:3] == (t.u.size, t.v.size, t.w.size) and t.u.size > 2


@pytest.mark.parametrize("make", ["environ", "passwd", "link", "folder", "device", "secret_csv", "binary"])
def test_hostile_tables_refused_without_echoing_content(tmp_path, make):
    (tmp_path / "secret.txt").write_text(f"{SECRET}=1\nroot:x:0:0\n")
    target = {
        "environ": "/proc/self/environ",
        "passwd": "/etc/passwd",
        "folder": str(tmp_path),
        "device": "/dev/zero",
    }.get(make)
    if make == "link":
        os.symlink(tmp_path / "secret.txt", tmp_path / "t.csv")
        target = "t.csv"
    if make == "secret_csv":
        (tmp_path / "s.csv").write_text(f"{SECRET},u,v\n1,2,3\n")
        target = "s.csv"
    if make == "binary":
        (tmp_path / "b.csv").write_bytes(b"u,v,w\n\xff\xfe" + SECRET.encode())
        target = "b.csv"
    os.environ["TILTCOPTER_TEST_SECRET"] = SECRET
    try:
        with pytest.raises(DescriptionError) as e:
            tc.Vehicle.from_toml(vehicle_file(tmp_path, target))
    finally:
        del os.environ["TILTCOPTER_TEST_SECRET"]
    msg = str(e.value)
    assert "\n" not in msg and "aero.table" in msg
    assert SECRET not in msg and "root:" not in msg


def test_oversized_table_refused_before_reading(tmp_path, monkeypatch):
    monkeypatch.setattr(aero, "MAX_TABLE_BYTES", 1000)
    (tmp_path / "big.csv").write_text(shipped()[:5000])
    with pytest.raises(DescriptionError, match="more than the 1000"):
        tc.Vehicle.from_toml(vehicle_file(tmp_path, "big.csv"))


@pytest.mark.parametrize("path, match", [("/dev/zero", "not a regular file"), ("/proc/self/environ", "toml"),
                                         ("/etc", "a folder")])
def test_vehicle_file_must_be_a_regular_toml_file(path, match):
    with pytest.raises(DescriptionError, match=match):
        tc.Vehicle.from_toml(path)


def test_vehicle_file_checks(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b'name = "\xff"\n')
    with pytest.raises(DescriptionError, match="not UTF-8"):
        tc.Vehicle.from_toml(bad)
    bad.write_text("a = " + "[" * 3000 + "]" * 3000 + "\n")
    with pytest.raises(DescriptionError, match="nested"):
        tc.Vehicle.from_toml(bad)
    empty = tmp_path / "empty.toml"
    empty.write_text("")
    with pytest.raises(DescriptionError, match="empty"):
        tc.Vehicle.from_toml(empty)
    shutil.copy(resources.files("tiltcopter.vehicles").joinpath("crazyflie.toml"), tmp_path / "cf.toml")
    assert tc.Vehicle.from_toml(tmp_path / "cf.toml") == tc.Vehicle.from_preset("crazyflie")
