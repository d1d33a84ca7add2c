"""Vehicle descriptions: presets, loading, and refusal of every invalid value."""

import math
import re
from importlib import resources

import numpy as np
import pytest

import tiltcopter as tc
from tiltcopter.vehicle import DescriptionError


def test_presets_listed_and_loadable():
    names = tc.presets()
    for required in ("double-tilt", "single-tilt", "traditional", "hummingbird", "crazyflie"):
        assert required in names
    for n in names:
        v = tc.Vehicle.from_preset(n)
        assert v.n_arms == 4 and v.mass > 0 and v.source


def test_architectures_share_the_frame():
    d, s, t = (tc.Vehicle.from_preset(n) for n in ("double-tilt", "single-tilt", "traditional"))
    assert (d.architecture, s.architecture, t.architecture) == ("double-tilt", "single-tilt", "traditional")
    assert d.mass == s.mass == t.mass == 1.0
    assert d.body == s.body == t.body
    assert d.arms[0].rotor == t.arms[0].rotor


def test_every_preset_value_has_a_source_comment():
    files = [p for p in resources.files("tiltcopter.vehicles").iterdir() if p.name.endswith(".toml")]
    assert files
    for f in files:
        for line in f.read_text().splitlines():
            m = re.match(r"\s*([A-Za-z_]+)\s*=\s*([-0-9.\[].*)", line)
            if m:
                assert "#" in line, f"{f.name}: {line.strip()!r} has no source comment"


def test_degrees_in_files_radians_inside():
    v = tc.Vehicle.from_preset("double-tilt")
    assert v.arms[0].alpha.max == pytest.approx(math.pi)
    assert tc.Vehicle.from_preset("crazyflie").arms[0].rotation_rpy[2] == pytest.approx(math.pi / 4)


def test_from_toml_round_trip(tmp_path):
    text = resources.files("tiltcopter.vehicles").joinpath("hummingbird.toml").read_text()
    p = tmp_path / "v.toml"
    p.write_text(text)
    assert tc.Vehicle.from_toml(p) == tc.Vehicle.from_preset("hummingbird")


def test_replace_derives_a_validated_copy():
    v = tc.Vehicle.from_preset("double-tilt")
    w = v.replace(body__mass=1.5, arms__rotor__k=1e-5)
    assert w.mass == 1.5 and all(a.rotor.k == 1e-5 for a in w.arms)
    assert v.mass == 1.0  # the original is untouched
    with pytest.raises(DescriptionError, match="mass"):
        v.replace(body__mass=-1.0)
    with pytest.raises(DescriptionError, match="names no field"):
        v.replace(body__colour=1)


def test_a_model_copy_flies_its_own_arms_not_the_originals_cached_arrays():
    """pydantic's ``model_copy`` copies the instance dict, where ``arrays`` is cached: a copy with
    new arms or a new body must recompute it, and fly at its own hover speed sqrt(m g / (N k))."""
    v = tc.Vehicle.from_preset("double-tilt")
    assert v.arrays.k[0] == v.arms[0].rotor.k          # cached on the original
    arms = tuple(a.model_copy(update={"rotor": a.rotor.model_copy(update={"k": 1.3 * a.rotor.k})}) for a in v.arms)
    w = v.model_copy(update={"arms": arms, "body": v.body.model_copy(update={"mass": 1.2})})
    np.testing.assert_array_equal(w.arrays.k, 1.3 * v.arrays.k)
    assert w.arrays.mass == 1.2 and v.arrays.mass == 1.0
    r = tc.simulate(w, 1.0, sensors=False)
    hover = math.sqrt(1.2 * w.gravity / (4 * 1.3 * v.arms[0].rotor.k))
    np.testing.assert_allclose(r.motor[0, -1, :4], hover, rtol=1e-3)
    assert abs(r.state[0, -1, 2]) < 1e-3


def test_arrays_kept_per_arms_equal_those_built_afresh():
    """``VehicleArrays`` keeps what depends on the arms alone per arms object: a body replaced
    (the arms kept) gets the same arm arrays and its own body's, equal field by field to a
    vehicle built from scratch with that body (other arms objects, nothing kept)."""
    from tiltcopter.vehicle import VehicleArrays
    v = tc.Vehicle.from_preset("double-tilt")
    w = v.replace(body__mass=1.3, body__inertia=[[0.012, 0, 0], [0, 0.013, 1e-4], [0, 1e-4, 0.021]])
    assert w.arms is v.arms and w.arrays.k is v.arrays.k
    fresh = tc.Vehicle.from_dict({"extends": "double-tilt", "body": {"mass": 1.3, "inertia": [
        [0.012, 0, 0], [0, 0.013, 1e-4], [0, 1e-4, 0.021]]}})
    assert fresh.arms is not v.arms
    for name in VehicleArrays.__slots__:
        a, b = getattr(w.arrays, name), getattr(fresh.arrays, name)
        for x, y in zip(a, b) if isinstance(a, tuple) else [(a, b)]:
            assert np.array_equal(x, y), name
    assert w.arrays.body_part[0] == pytest.approx(1.3 - v.arrays.part_mass.sum())
    assert not np.array_equal(w.arrays.body_part[2], v.arrays.body_part[2])


def test_frozen():
    v = tc.Vehicle.from_preset("double-tilt")
    with pytest.raises(Exception):
        v.body.mass = 2.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        v.arrays.k[0] = 1.0


def base_dict():
    return {
        "name": "t", "n_arms": 4,
        "body": {"mass": 1.0, "inertia": [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.02]], "size": [0.1, 0.1, 0.1]},
        "arm": {"L": [0.2, 0, 0], "rotor": {"k": 1e-5, "b": 1e-7, "inertia": 1e-5, "diameter": 0.2,
                                            "clearance": 0.05, "max_speed": 800.0}},
    }


def with_(path, value):
    d = base_dict()
    t = d
    for p in path[:-1]:
        t = t.setdefault(p, {})
    t[path[-1]] = value
    return d


@pytest.mark.parametrize("path, value, field", [
    (("body", "mass"), -1.0, "body.mass"),
    (("body", "mass"), float("nan"), "body.mass"),
    (("body", "inertia"), [[0.01, 0.001, 0], [0, 0.01, 0], [0, 0, 0.02]], "symmetric"),
    (("body", "inertia"), [[0.01, 0, 0], [0, -0.01, 0], [0, 0, 0.02]], "positive definite"),
    (("body", "inertia"), [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.05]], "triangle"),
    (("body", "size"), [0.1, 0.0, 0.1], "size"),
    (("n_arms",), 0, "n_arms"),
    (("spin",), [1, -1, 1], "spin"),
    (("arm", "alpha"), {"min_deg": 100, "max_deg": 20}, "out of order"),
    (("arm", "alpha"), {"min_deg": 0, "max_deg": 80, "fixed_deg": 90}, "outside"),
    (("arm", "rotor", "k"), 0.0, "rotor.k"),
    (("arm", "rotor", "spin"), 2, "spin"),
    (("arm", "L"), [0.2, 0.0], "L"),
    (("arm", "colour"), "red", "colour"),
    (("gravity",), float("inf"), "gravity"),
])
def test_invalid_values_are_refused_with_field_and_reason(path, value, field):
    with pytest.raises(DescriptionError, match=re.escape(field)) as e:
        tc.Vehicle.from_dict(with_(path, value), origin="test.toml")
    msg = str(e.value)
    assert msg.startswith("test.toml:") and "\n" not in msg


def test_no_arms_refused():
    d = base_dict()
    d.pop("n_arms"), d.pop("arm")
    d["arms"] = []
    with pytest.raises(DescriptionError, match="arms"):
        tc.Vehicle.from_dict(d)


def test_unknown_preset_and_missing_file(tmp_path):
    with pytest.raises(DescriptionError, match="choose one of"):
        tc.Vehicle.from_preset("nope")
    with pytest.raises(DescriptionError, match="no such file"):
        tc.Vehicle.from_toml(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("mass = ")
    with pytest.raises(DescriptionError, match="not valid TOML"):
        tc.Vehicle.from_toml(bad)


def test_n_arm_frames_place_arms_evenly():
    d = base_dict() | {"n_arms": 6, "spin": [1, -1] * 3}
    v = tc.Vehicle.from_dict(d)
    az = [np.arctan2(R[1, 0], R[0, 0]) for R in v.arrays.R_BA]
    np.testing.assert_allclose(np.unwrap(az), np.arange(6) * np.pi / 3, atol=1e-12)


def test_spinning_inertia_is_propeller_plus_motor_rotor_everywhere():
    """One value, ``I_p + I_m`` from the preset, in the motor's dynamics, the model's arrays
    (reaction and gyroscopic torques) and the engine's parameters."""
    from tiltcopter.engine import kernels as k
    from tiltcopter.engine.batch import vehicle_row
    from tiltcopter.plant.motor import motor_params
    from tiltcopter.plant.wind import Wind, wind_filter

    v = tc.Vehicle.from_preset("double-tilt")
    I_s = 3.0e-05 + 6.912e-06                      # the preset's propeller and motor rotor
    np.testing.assert_allclose(v.arrays.spin_inertia, I_s, rtol=1e-15)
    np.testing.assert_allclose(motor_params(v).J, I_s, rtol=1e-15)
    row = vehicle_row(v, None, gyroscopic=True, sensors=False, noise=False, wind_filter=wind_filter(Wind(), 1e-3))
    np.testing.assert_allclose(row[k.NV:].reshape(k.NR, 4)[k.R_IP], I_s, rtol=1e-15)
    # a lag motor has no rotor of its own to add
    hb = tc.Vehicle.from_preset("hummingbird")
    np.testing.assert_array_equal(hb.arrays.spin_inertia, [a.rotor.inertia for a in hb.arms])
