"""A sweep on a dask cluster gives exactly the records of the local run, whatever the number of
workers and the chunking; the warm-up plugin readies every worker."""

import math

import pytest

from tiltcopter.distributed import WarmKernels, cluster_roll_sweep
from tiltcopter.sweep import paper_setup, roll_sweep, tuned_setup


@pytest.mark.parametrize("workers, chunk", [(1, 5), (2, 2), (3, 1)])
def test_cluster_sweep_equals_local_sweep(workers, chunk):
    from distributed import Client, LocalCluster

    rolls = [-30.0, 0.0, 20.0, 45.0, 60.0]
    setups = [paper_setup(), tuned_setup("exact")]
    local = roll_sweep(rolls_deg=rolls, setups=setups, seed=7)
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        remote = cluster_roll_sweep(client, rolls_deg=rolls, setups=setups, chunk_size=chunk, seed=7)
    assert len(remote) == len(local) == 10
    _same_records(local, remote)


def _same_records(local, remote):
    assert len(local) == len(remote)
    for a, b in zip(local, remote):
        assert a.keys() == b.keys()
        for k in a:
            assert a[k] == b[k] or (isinstance(a[k], float) and math.isnan(a[k]) and math.isnan(b[k])), k


def test_warm_plugin_readies_every_worker():
    """``WarmKernels`` runs the warm-up on each worker as it is registered (the kernels load from
    the cache the suite has filled), and the workers fly at once afterwards."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        client.register_plugin(WarmKernels())
        secs = client.run(lambda dask_worker: dask_worker.plugins[WarmKernels.name].seconds)
        assert len(secs) == 2 and all(s > 0 for s in secs.values())
        recs = cluster_roll_sweep(client, rolls_deg=[0.0, 30.0], setups=[tuned_setup("exact")], chunk_size=1, seed=3)
    _same_records(roll_sweep(rolls_deg=[0.0, 30.0], setups=[tuned_setup("exact")], seed=3), recs)


def test_interrupted_sweep_resumes_on_a_cluster(tmp_path):
    """Chunks finished before an interruption are read back; the cluster flies only the rest, and
    the file holds the records of one uninterrupted local sweep."""
    from distributed import Client, LocalCluster

    from tiltcopter.metrics import json_record
    from tiltcopter.sweep import roll_sweep_to_file
    from tiltcopter.vehicle import Vehicle

    v = Vehicle.from_preset("double-tilt")
    rolls, setups, out = [-30.0, 0.0, 20.0, 45.0, 60.0], [paper_setup()], tmp_path / "s.json"

    def stop_after_two(done, total):
        if done == 2:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        roll_sweep_to_file(out, v, rolls, setups, chunk_size=1, seed=7, progress=stop_after_two)
    assert len(list((tmp_path / "s.json.parts").glob("chunk-*.json"))) == 2 and not out.exists()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        recs, resumed, flown = roll_sweep_to_file(out, v, rolls, setups, chunk_size=1, seed=7, client=client)
    assert (resumed, flown) == (2, 3)
    assert recs == [json_record(r) for r in roll_sweep(v, rolls, setups, seed=7)]
    import json
    assert json.loads(out.read_text()) == recs
