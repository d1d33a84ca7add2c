"""The attitude envelope: trim's margins against closed-loop holds, on a coarse roll x pitch grid."""

import json
import math

import numpy as np
import pytest

import tiltcopter
from tiltcopter import Vehicle
from tiltcopter.cli import main
from tiltcopter.envelope import HOLD_LIMITS, check_attitude, envelope_angles_deg, envelope_map
from tiltcopter.errors import InputError

ROLLS, PITCHES = [0.0, 60.0, 85.0, 90.0], [-85.0, 0.0, 45.0]


@pytest.fixture(scope="module")
def emap():
    # one batch of 12 short holds: margin from 90 deg (level) to 0 (on a stop)
    return envelope_map(Vehicle.from_preset("double-tilt"), ROLLS, PITCHES, hold_time=1.0)


def test_default_grid_is_15_deg_and_finer_near_the_edges():
    a = envelope_angles_deg()
    assert set(np.arange(-90.0, 91.0, 15.0)) <= set(a)
    assert {80.0, 85.0, -80.0, -85.0} <= set(a) and 70.0 not in set(a)
    assert a.size == 17 and np.all(np.diff(a) > 0)
    with pytest.raises(InputError, match="step_deg"):
        envelope_angles_deg(0.0)


def test_every_point_with_margin_holds_and_every_point_without_is_refused(emap):
    v = Vehicle.from_preset("double-tilt")
    pts = emap["points"]
    assert [(p["roll_deg"], p["pitch_deg"]) for p in pts] == [(r, p) for r in ROLLS for p in PITCHES]
    for p in pts:
        t = tiltcopter.trim(v, math.radians(p["roll_deg"]), math.radians(p["pitch_deg"]))
        assert p["has_margin"] is t.has_margin()
        assert p["servo_margin_deg"] == pytest.approx(math.degrees(t.servo_margin), abs=1e-9)
        if p["has_margin"]:
            # held, and by far: millimetres and mrad where the bounds are 100 mm and 100 mrad
            assert p["status"] == "held" and p["held"] and p["reason"] == ""
            assert p["max_position_error_m"] < 0.01 and p["max_attitude_error_rad"] < 0.02
        else:
            assert p["status"] == "refused" and "servo travel margin" in p["reason"] and "below 5 deg" in p["reason"]
    by = {(p["roll_deg"], p["pitch_deg"]): p for p in pts}
    # pure rolls: margin 90 - |roll| (closed form); 85 deg is exactly the 5 deg threshold and holds
    for r in ROLLS:
        assert by[(r, 0.0)]["servo_margin_deg"] == pytest.approx(90.0 - r, abs=1e-6)
    assert by[(85.0, 0.0)]["status"] == "held" and by[(90.0, 0.0)]["status"] == "refused"
    # the refusal is not cosmetic: flown anyway, a point on its stops (the allocators keep every
    # command within the servos' travel, so the servos sit on their stops) holds far worse than
    # any point with margin
    lost = by[(90.0, -85.0)]
    assert not lost["has_margin"]
    kept = [p for p in pts if p["has_margin"]]
    assert lost["max_position_error_m"] > 10 * max(p["max_position_error_m"] for p in kept)
    assert lost["max_attitude_error_rad"] > 3 * max(p["max_attitude_error_rad"] for p in kept)
    assert lost["max_position_error_m"] > 0.3 * HOLD_LIMITS["max_position_error_m"]
    assert sum(p["status"] == "held" for p in pts) == 6 and sum(p["status"] == "lost" for p in pts) == 0


def test_check_attitude_refuses_with_the_reason():
    v = Vehicle.from_preset("double-tilt")
    assert check_attitude(v, math.radians(45.0), 0.0).servo_margin == pytest.approx(math.radians(45.0))
    with pytest.raises(InputError, match=r"roll 90 deg, pitch 0 deg refused .*servo travel margin 0.00 deg"):
        check_attitude(v, math.radians(90.0), 0.0)
    assert check_attitude(v, math.radians(90.0), 0.0, servo_margin=0.0).feasible   # no threshold: trim alone


def test_envelope_map_refuses_bad_input():
    with pytest.raises(InputError, match="roll_deg"):
        envelope_map(None, [100.0], [0.0])
    with pytest.raises(InputError, match="hold_time"):
        envelope_map(None, [0.0], [0.0], hold_time=0.0)


def test_cli_envelope_writes_a_run_folder(tmp_path, capsys):
    out = tmp_path / "env"
    assert main(["envelope", "--step-deg", "90", "--edge-deg", "90", "--edge-step-deg", "90", "--hold-time", "0.5",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "9 attitudes: 1 held with margin, 0 lost with margin, 8 refused" in text
    data = json.loads((out / "envelope.json").read_text())
    assert data["roll_deg"] == [-90.0, 0.0, 90.0] and len(data["points"]) == 9
    level = data["points"][4]
    assert level["status"] == "held" and level["servo_margin_deg"] == pytest.approx(90.0)
    assert (out / "envelope.png").stat().st_size > 10_000 and (out / "complete.json").exists()
    assert main(["envelope", "--step-deg", "1", "--edge-step-deg", "1"]) == 2
    assert "at most 2000" in capsys.readouterr().err
