"""The paper's Sec. 5 experiment, reduced: the envelope and the error bounds must hold (issue: beat the paper)."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tiltcopter.sweep import paper_level_setup, paper_setup, roll_sweep, tuned_setup

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tuned():
    recs = roll_sweep(rolls_deg=[-80.0, -55.0, 0.0, 55.0, 80.0], setups=[tuned_setup("exact")])
    return {r["roll_deg"]: r for r in recs}


@pytest.fixture(scope="module")
def paper():
    recs = roll_sweep(rolls_deg=[0.0, 30.0, 55.0, 90.0], setups=[paper_setup()])
    return {r["roll_deg"]: r for r in recs}


def test_ours_is_stable_across_the_envelope(tuned):
    for roll, r in tuned.items():
        assert r["stable"] and r["status"] == "finished", (roll, r["status"])


def test_ours_beats_the_paper_at_55_deg(tuned):
    # the paper: about 20 mm and 60 mrad at 55 deg; the bounds: 5 mm and 15 mrad over the manoeuvre
    for roll in (55.0, -55.0):
        assert tuned[roll]["max_position_error_m"] <= 5e-3, tuned[roll]["max_position_error_m"]
        assert tuned[roll]["max_attitude_error_rad"] <= 15e-3, tuned[roll]["max_attitude_error_rad"]


def test_paper_setup_roll_error_grows_with_roll(paper):
    rms = [paper[r]["rms_roll_roll"] for r in (0.0, 30.0, 55.0)]
    assert rms[0] < rms[1] < rms[2]
    assert rms[2] > 5 * rms[0]
    # the lever L cos(roll) of a thrust difference vanishes at 90 deg: no roll authority left
    assert not paper[90.0]["stable"]


def test_level_mixer_loses_stability_at_moderate_roll():
    recs = {r["roll_deg"]: r for r in roll_sweep(rolls_deg=[0.0, 60.0], setups=[paper_level_setup()])}
    assert recs[0.0]["stable"] and not recs[60.0]["stable"]


def test_records_hold_the_documented_fields(tuned):
    r = tuned[55.0]
    for key in ("allocator", "roll_deg", "stable", "max_position_error_m", "max_attitude_error_rad"):
        assert key in r
    for phase in ("roll", "translate"):
        for axis in ("x", "y", "z", "roll", "pitch", "yaw"):
            assert math.isfinite(r[f"rms_{phase}_{axis}"])
    assert r["allocator"] == "exact"
    assert r["all_energy"] > 0 and r["all_peak_rotor_speed"] > 0


def test_example_writes_the_json_records(tmp_path):
    out = tmp_path / "sweep.json"
    subprocess.run([sys.executable, str(ROOT / "examples" / "paper_sweep.py"), "--out", str(out), "--quick",
                    "--step-deg", "45", "--max-deg", "45"], check=True, capture_output=True, timeout=600)
    recs = json.loads(out.read_text())
    assert {r["allocator"] for r in recs} == {"paper", "exact"}
    assert sorted({r["roll_deg"] for r in recs}) == [-45.0, 0.0, 45.0]
    assert (tmp_path / "allocator_comparison.png").exists()


def test_ours_holds_the_bounds_with_the_effects_the_paper_neglects():
    # servo reaction torque and rotor gyroscopic torque, both switched on (Sec. 2.2 neglects them)
    on, = roll_sweep(rolls_deg=[55.0], setups=[tuned_setup("exact")], servo_reaction=True, gyroscopic=True)
    off, = roll_sweep(rolls_deg=[55.0], setups=[tuned_setup("exact")], servo_reaction=False, gyroscopic=False)
    assert on["stable"] and on["max_position_error_m"] <= 5e-3 and on["max_attitude_error_rad"] <= 15e-3
    assert on["max_attitude_error_rad"] != off["max_attitude_error_rad"]  # the effects did act
