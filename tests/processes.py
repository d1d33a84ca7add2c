"""Real command-line processes for the tests: the package's source on their path, and a
resumable sweep stopped by a signal once it has finished some chunks."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

SRC = str(Path(__file__).resolve().parents[1] / "src")


def env() -> dict:
    """This process's environment with the package's source first on ``PYTHONPATH``."""
    return {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}


def _default_sigint():
    """The child takes SIGINT as a user's Ctrl-C even when this process was started in the
    background of a script, where SIGINT is ignored and a child would inherit that."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def interrupt(args: list, parts: Path, sig: int, at_least: int):
    """Start ``tiltcopter args`` as a real process, let it write ``at_least`` finished chunks
    (``chunk-*.json`` in ``parts``), then send ``sig``: ``(return code, stderr, chunks on disk)``."""
    p = subprocess.Popen([sys.executable, "-m", "tiltcopter", *args], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=env(), preexec_fn=_default_sigint)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and p.poll() is None:
        if parts.is_dir() and len(list(parts.glob("chunk-*.json"))) >= at_least:
            break
        time.sleep(0.005)
    assert p.poll() is None, "the sweep ended before it could be interrupted"
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    return p.returncode, err, sorted(parts.glob("chunk-*.json"))
