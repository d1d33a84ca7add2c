"""Sweeps beyond one machine: the roll sweep split into chunks on a dask.distributed cluster.

Each chunk of set-points runs ``sweep.roll_sweep`` on a worker with the seeds the set-points
would have had in one local run, so the records are the same, whatever the chunking and
whichever worker runs a chunk.  ``pip install 'tiltcopter[cluster]'`` brings dask.distributed.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .errors import InputError

__all__ = ["cluster_roll_sweep", "WarmKernels"]

try:
    from distributed import WorkerPlugin as _WorkerPlugin
except ImportError:         # without the cluster extra the plugin cannot be registered anyway
    _WorkerPlugin = object


class WarmKernels(_WorkerPlugin):
    """A dask worker plugin that compiles (or loads) the engine's kernels when a worker starts:
    ``client.register_plugin(WarmKernels())``.  Workers of one machine take turns (a file lock in
    the cache folder), so the first compiles and the others load what it cached; with
    ``TILTCOPTER_CACHE_DIR`` on a shared file system a cluster compiles once per node kind."""

    name = "tiltcopter-warm-kernels"

    def setup(self, worker=None):
        from .engine.compiling import warm

        self.seconds = warm()


def _chunk(vehicle, rolls, setups, seeds, kwargs):
    from .sweep import roll_sweep

    return roll_sweep(vehicle, rolls, setups, seeds=seeds, **kwargs)


def cluster_roll_sweep(client, vehicle=None, rolls_deg: Sequence[float] | None = None, setups=None, *,
                       chunk_size: int = 8, seed: int = 0, **kwargs) -> list[dict]:
    """``roll_sweep`` over a ``dask.distributed.Client`` (or its address), ``chunk_size`` set-points a task.

    Returns the records in the order a local ``roll_sweep`` gives them (set-up major, then set-point).
    """
    from .sweep import EXTENDED_ROLLS_DEG, default_setups
    from .vehicle import Vehicle

    if isinstance(client, str):
        from distributed import Client

        client = Client(client)
    if chunk_size < 1:
        raise InputError(f"chunk_size must be at least 1 set-point, got {chunk_size}")
    vehicle = Vehicle.from_preset("double-tilt") if vehicle is None else vehicle
    rolls = [float(r) for r in (EXTENDED_ROLLS_DEG if rolls_deg is None else rolls_deg)]
    setups = default_setups() if setups is None else list(setups)
    seeds = seed + np.arange(len(rolls))
    futures = []
    for s in setups:
        for k in range(0, len(rolls), chunk_size):
            futures.append(client.submit(_chunk, vehicle, rolls[k:k + chunk_size], [s], seeds[k:k + chunk_size],
                                         kwargs, pure=False))
    out = []
    for part in client.gather(futures):
        out.extend(part)
    return out
