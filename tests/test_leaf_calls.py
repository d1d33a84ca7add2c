"""The loop's calls of its leaf kernels pass only the array fields a leaf reads (data and
shape; strides for a non-contiguous layout); the others are left undefined, which saves the
stores of most of a call's arguments.  Were a leaf to read one (a reference count, .size, a stride),
it would read garbage: here the kernels are compiled afresh with those fields set to an
address and sizes that would crash or change the numbers, and the flights must equal this
process's bit for bit."""

import os
import subprocess
import sys

import numpy as np

from processes import env

_FLIGHTS = '''
import sys, numpy as np, tiltcopter as tc
from tiltcopter.plant import Wind
from tiltcopter.plant.faults import Fault

def flights():
    v = tc.Vehicle.from_preset("double-tilt")
    ref = [0.3, -0.2, 1.0, np.sin(0.1), 0.0, 0.0, np.cos(0.1)]     # rolled 0.2 rad
    wind = Wind(mean_W=(2.0, 0, 0), turbulence="dryden", w20=5.0)
    out = [Fault(rotor=1, time=0.05, kind="coast", told_after=0.02)]
    runs = [tc.simulate(v, 0.1, reference=ref, wind=wind, faults=out),
            tc.simulate([v] * 9, 0.1, reference=ref, wind=wind, faults=out, seeds=list(range(9))),
            tc.simulate([v] * 9, 0.1, reference=ref, sensors=False),
            tc.simulate(v, 0.1, reference=ref, sensors=False)]
    return {f"{j}_{name}": getattr(r, name) for j, r in enumerate(runs)
            for name in ("state", "servo", "motor", "commands", "measurement", "wrench", "status")}

if __name__ == "__main__":
    np.savez(sys.argv[1], **flights())
'''


def test_leaves_read_no_array_field_the_loop_leaves_undefined(tmp_path):
    script = tmp_path / "flights.py"
    script.write_text(_FLIGHTS)
    e = env()
    e.update(TILTCOPTER_LEAN_POISON=hex(0x7FF8DEAD00000001), TILTCOPTER_CACHE_DIR=str(tmp_path / "cache"),
             NUMBA_CACHE_DIR=str(tmp_path / "numba"), TILTCOPTER_HELPER="1")    # no helper: all compiled here
    done = subprocess.run([sys.executable, str(script), str(tmp_path / "poisoned.npz")], env=e, capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    ns = {"__name__": "flights"}
    exec(_FLIGHTS, ns)
    here = ns["flights"]()
    poisoned = np.load(tmp_path / "poisoned.npz")
    assert sorted(poisoned.files) == sorted(here)
    for name, a in here.items():
        assert np.array_equal(poisoned[name], a, equal_nan=True), name
    assert all(np.isfinite(here[f"{j}_state"]).all() for j in range(4))
    # the poison reached the kernels: the compiled callers hold it
    blobs = [p.read_bytes() for p in (tmp_path / "cache").rglob("*.nbc")]
    assert any((0x7FF8DEAD00000001).to_bytes(8, "little") in b for b in blobs)
    assert os.environ.get("TILTCOPTER_LEAN_POISON") is None
