"""Progress goes to stderr, only on a terminal or when asked, never on stdout; run and sweep end
with a summary table on stdout whose numbers are the records' own; --figure-format reaches the
run folder."""

import io
import json
import os
import pty
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tiltcopter import progress as progress_mod
from tiltcopter.cli import main
from tiltcopter.files import COMPLETE

SRC = str(Path(__file__).resolve().parents[1] / "src")
SWEEP = ["sweep", "--setups", "paper", "tuned", "--max-deg", "10", "--step-deg", "5", "--chunk-size", "2", "--no-noise"]


def _env():
    return {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_bar_and_step_lines():
    term = _Terminal()
    p = progress_mod.Progress("auto", term)
    with p.bar(4, "sweep", "chunks") as bar:
        for done in (1, 2, 3, 4):
            bar.update(done)
    lines = term.getvalue().split("\r")[1:]
    assert len(lines) == 5 and lines[-1].endswith("\n")
    assert "[#######.....................] 1/4 chunks  25 %" in lines[0] and "left" in lines[1]
    assert "[############################] 4/4 chunks 100 %" in lines[-1] and "left" not in lines[-1]
    log = io.StringIO()                                    # not a terminal: nothing unless asked
    with progress_mod.Progress("auto", log).bar(2, "sweep") as bar:
        bar.update(1)
    assert log.getvalue() == ""
    with progress_mod.Progress("on", log).bar(2, "sweep") as bar:
        bar.update(1)
        bar.update(2)
    assert "\r" not in log.getvalue() and log.getvalue().count("\n") == 2     # whole lines in a log
    assert progress_mod.Progress("off", _Terminal()).enabled is False


def test_a_step_shows_only_after_its_threshold(monkeypatch):
    term = _Terminal()
    p = progress_mod.Progress("on", term)
    with p.step("quick"):
        pass
    assert term.getvalue() == ""
    monkeypatch.setattr(progress_mod, "STEP_AFTER_S", 0.05)
    with p.step("flying"):
        time.sleep(0.7)
    text = term.getvalue()
    assert "tiltcopter: flying ... 0 s" in text and "tiltcopter: flying: done in 0." in text and text.endswith("\n")


def _sweep_process(out, progress, stderr_tty: bool):
    """The sweep as a real process; stdout a pipe, stderr a pipe or a terminal (a pty)."""
    argv = [sys.executable, "-m", "tiltcopter", *SWEEP, "--out", str(out),
            *(["--progress", progress] if progress else [])]
    if not stderr_tty:
        r = subprocess.run(argv, capture_output=True, text=True, env=_env(), timeout=300)
        return r.returncode, r.stdout, r.stderr
    master, slave = pty.openpty()
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=slave, text=True, env=_env())
    os.close(slave)
    err = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:
            break
        if not chunk:
            break
        err += chunk
    out_text = p.stdout.read()
    p.wait(timeout=300)
    os.close(master)
    return p.returncode, out_text, err.decode()


@pytest.mark.parametrize("progress, tty, shown", [(None, False, False), ("on", False, True), (None, True, True),
                                                   ("off", True, False)])
def test_sweep_progress_on_stderr_only(tmp_path, progress, tty, shown):
    code, out, err = _sweep_process(tmp_path / "s.json", progress, tty)
    assert code == 0, err
    assert ("tiltcopter: sweep [" in err) == shown
    if shown:
        assert "6/6 chunks 100 %" in err.replace("\r", "\n")
        assert ("\r" in err) == tty
    assert "tiltcopter: sweep [" not in out and "\r" not in out
    assert out.splitlines()[0].split() == ["setup", "roll_deg", "stable", "max", "pos", "mm", "max", "att", "mrad"]


def _table_after(text: str, title: str) -> list[list[str]]:
    lines = text.splitlines()
    k = lines.index(next(ln for ln in lines if ln.startswith(title)))
    return [ln.split() for ln in lines[k + 2:] if ln.strip()]


def test_sweep_summary_table_is_the_records(tmp_path, capsys):
    out = tmp_path / "s.json"
    assert main([*SWEEP, "--max-deg", "90", "--step-deg", "30", "--out", str(out)]) == 0
    rows = _table_after(capsys.readouterr().out, "summary")
    recs = json.loads(out.read_text())
    assert [r[0] for r in rows] == ["paper", "tuned-exact"]
    for row in rows:
        rs = [r for r in recs if r["setup"] == row[0]]
        fin = [r for r in rs if r["status"] == "finished"]
        assert int(row[1]) == len(rs) == 7 and int(row[2]) == len(rs) - len(fin)
        assert int(row[3]) == sum(r["stable"] for r in rs)
        pos = [r["max_position_error_m"] for r in fin]
        att = [r["max_attitude_error_rad"] for r in fin]
        assert [float(x) for x in row[4:8]] == pytest.approx(
            [1e3 * statistics.median(pos), 1e3 * max(pos), 1e3 * statistics.median(att), 1e3 * max(att)], abs=0.006)
    assert any(int(r[2]) > 0 for r in rows)        # +-90 deg ends early for the paper's set-up


def test_run_summary_and_figure_format(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--roll-deg", "30", "--figure-format", "svg", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    rows = {r[0]: r[1:] for r in _table_after(text, "summary")}
    m = json.loads((out / "metrics.json").read_text())
    assert list(rows) == ["roll", "translate", "all"]
    for ph, vals in rows.items():
        want = [m[f"rms_{ph}_position"], m[f"max_{ph}_position"], m[f"rms_{ph}_attitude"], m[f"max_{ph}_attitude"]]
        assert [float(v) for v in vals] == pytest.approx([1e3 * w for w in want], abs=0.006)
    files = json.loads((out / COMPLETE).read_text())["files"]
    assert {"attitude.svg", "position.svg"} <= set(files) and not (out / "attitude.png").exists()
    assert (out / "attitude.svg").read_text().lstrip().startswith("<?xml")
    assert main(["run", "--figure-format", "gif", "--out", str(tmp_path / "x")]) == 2
    assert "invalid choice: 'gif'" in capsys.readouterr().err


def test_analysis_figures_take_the_format_too(tmp_path, capsys):
    out = tmp_path / "pas"
    assert main(["passage", "--width", "0.5", "--height", "0.3", "--figure-format", "pdf", "--out", str(out)]) == 0
    files = set(json.loads((out / COMPLETE).read_text())["files"])
    assert files == {"passage.json", "fig8-tunnel-section.pdf", "fig11-window.pdf", "fig11-window-plan.pdf"}
    assert all((out / f).read_bytes()[:5] == b"%PDF-" for f in files if f.endswith(".pdf"))
