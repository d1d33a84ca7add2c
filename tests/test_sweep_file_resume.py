"""A scenario file's sweep resumes like the roll sweep: a real ``tiltcopter sweep FILE`` process
stopped by SIGKILL or SIGINT, then the same command, recomputes nothing finished and loses or
duplicates no point; the records equal those of an uninterrupted sweep."""

import fcntl
import json
import signal
from pathlib import Path

import pyarrow.parquet as pq
import pytest

import tiltcopter.scenariofile as sf
from processes import interrupt
from tiltcopter.cli import main
from tiltcopter.files import COMPLETE

ROLLS = [float(r) for r in range(-30, 31, 5)]
SCENARIO = """
name = "resume"
seed = 3
[vehicle]
preset = "double-tilt"
[controller]
setup = "paper"
[sensors]
noise = false
[reference]
kind = "paper"
[sweep.axes]
"reference.roll_deg" = { start = -30.0, stop = 30.0, step = 5.0 }
"""


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    f = tmp_path_factory.mktemp("scenario") / "resume.toml"
    f.write_text(SCENARIO)
    return f


@pytest.fixture(scope="module")
def whole(scenario, tmp_path_factory):
    out = tmp_path_factory.mktemp("whole") / "run"
    assert main(["sweep", str(scenario), "--out", str(out), "--chunk-size", "1"]) == 0
    return out


def _interrupt(scenario, out: Path, sig: int, at_least: int = 3):
    return interrupt(["sweep", str(scenario), "--out", str(out), "--chunk-size", "1"], out / sf.PARTS, sig, at_least)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_file_sweep_resumes_after_a_kill(tmp_path, scenario, whole, sig, monkeypatch, capsys):
    out = tmp_path / "run"
    code, err, done = _interrupt(scenario, out, sig)
    if sig == signal.SIGINT:
        assert code == 130 and "resumes" in err and "Traceback" not in err
    else:
        assert code == -signal.SIGKILL
    assert 3 <= len(done) < len(ROLLS) and not (out / COMPLETE).exists() and not (out / "sweep.json").exists()
    finished = {json.loads(f.read_text())[0]["point"]["reference.roll_deg"] for f in done}
    flown = []
    real = sf.run_points
    monkeypatch.setattr(sf, "run_points", lambda scs, *a, **k: flown.extend(s.reference.roll_deg for s in scs)
                        or real(scs, *a, **k))
    assert main(["sweep", str(scenario), "--out", str(out), "--chunk-size", "1"]) == 0
    text = capsys.readouterr().out
    assert f"({len(done)} finished chunks read back" in text and f"run folder: {out} " in text
    assert sorted(flown) == sorted(set(ROLLS) - finished)          # the missing points, each once
    assert len(flown) == len(ROLLS) - len(done)                    # nothing finished flown again
    print(f"\n{signal.Signals(sig).name}: stopped after {len(done)} of {len(ROLLS)} points; the same command flew "
          f"the other {len(flown)}")
    recs = json.loads((out / "sweep.json").read_text())
    assert [r["point"]["reference.roll_deg"] for r in recs] == ROLLS          # none lost, none twice
    assert (out / "sweep.json").read_bytes() == (whole / "sweep.json").read_bytes()
    assert pq.read_table(out / "sweep.parquet").equals(pq.read_table(whole / "sweep.parquet"))
    assert (out / "scenario.toml").read_bytes() == (whole / "scenario.toml").read_bytes()
    assert json.loads((out / COMPLETE).read_text())["status"] == "complete"
    assert not (out / sf.PARTS).exists() and sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_a_finished_or_different_sweep_is_not_resumed(tmp_path, scenario, whole, capsys):
    """The same command after a complete sweep makes a new folder; so does another sweep over an
    interrupted one's folder (whose chunks are left alone); a sweep another process is writing is refused."""
    out = tmp_path / "run"
    code, _, done = _interrupt(scenario, out, signal.SIGKILL)
    other = scenario.with_name("other.toml")
    other.write_text(SCENARIO.replace("seed = 3", "seed = 4").replace("step = 5.0", "step = 30.0"))
    assert main(["sweep", str(other), "--out", str(out), "--chunk-size", "1"]) == 0
    assert f"{out} holds another run: this one writes to {out}-2" in capsys.readouterr().out
    assert len(json.loads((tmp_path / "run-2" / "sweep.json").read_text())) == 3
    assert sorted((out / sf.PARTS).glob("chunk-*.json")) == done
    with open(out / sf.PARTS / "lock", "a") as lock:          # as a running sweep holds it
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        assert main(["sweep", str(scenario), "--out", str(out), "--chunk-size", "1"]) == 2
        err = capsys.readouterr().err
        assert "another sweep is writing it now" in err and err.count("\n") == 1
    assert main(["sweep", str(other), "--out", str(tmp_path / "run-2"), "--chunk-size", "1"]) == 0
    assert "this one writes to" in capsys.readouterr().out and (tmp_path / "run-2-2" / COMPLETE).exists()
    # a different chunking is another sweep's manifest: not mixed with these chunks
    assert main(["sweep", str(scenario), "--out", str(out), "--chunk-size", "2"]) == 0
    assert (tmp_path / "run-3" / COMPLETE).exists() and sorted((out / sf.PARTS).glob("chunk-*.json")) == done
