"""A fresh local cluster of two worker processes warming the engine's kernels with an empty cache.

``tiltcopter.distributed.WarmKernels`` runs ``engine.compiling.warm`` on each worker when it
starts; the workers of one machine take turns on a file lock in the cache folder, so the first
compiles and the second loads what it cached.  Prints each worker's warm-up time, then the time of
a roll sweep on the warmed cluster, and one JSON line.
Run: ``python benchmarks/cluster_warm.py`` (needs the ``cluster`` extra).
"""

import json
import os
import tempfile
import time


def main():
    with tempfile.TemporaryDirectory() as cache:
        os.environ.pop("NUMBA_CACHE_DIR", None)
        os.environ["TILTCOPTER_CACHE_DIR"] = cache      # inherited by the worker processes
        from distributed import Client, LocalCluster

        from tiltcopter.distributed import WarmKernels, cluster_roll_sweep
        from tiltcopter.sweep import tuned_setup

        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
                Client(cluster) as client:
            t = time.perf_counter()
            client.register_plugin(WarmKernels())
            warm_wall = time.perf_counter() - t
            per_worker = client.run(lambda dask_worker: dask_worker.plugins["tiltcopter-warm-kernels"].seconds)
            t = time.perf_counter()
            cluster_roll_sweep(client, rolls_deg=[-45.0, 0.0, 30.0, 60.0], setups=[tuned_setup("exact")], chunk_size=2)
            sweep = time.perf_counter() - t
    secs = sorted(per_worker.values())
    print(f"warm-up of 2 fresh workers, empty cache: {warm_wall:.1f} s wall; per worker {secs[0]:.1f} s and "
          f"{secs[1]:.1f} s (one compiles, the other waits its turn and loads)")
    print(f"then a roll sweep of 4 set-points in 2 tasks: {sweep:.2f} s")
    print(json.dumps({"warm_wall_s": warm_wall, "warm_worker_s": secs, "sweep_s": sweep}))


if __name__ == "__main__":
    main()
