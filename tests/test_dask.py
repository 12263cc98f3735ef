"""The Dask path: experiments on a real dask.distributed LocalCluster (loopback) give the local numbers."""
import json

import pytest

from chains.cli import main

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, silence_logs=40) as c:
        yield c


@pytest.mark.parametrize("args, field", [
    (["run", "chain", "--runs", "3", "--generations", "2", "--t-learn", "1m", "--no-progress"], "chains"),
    (["run", "pair", "--runs", "3", "--t-learn", "1m", "--no-render", "--no-progress"], "runs"),
], ids=["chain", "pair"])
def test_experiment_on_dask_equals_local(tmp_path, cluster, args, field):
    assert main(args + ["--out", str(tmp_path / "local")]) == 0
    assert main(args + ["--dask", cluster.scheduler_address, "--out", str(tmp_path / "dask")]) == 0
    local = json.loads((tmp_path / "local" / "summary.json").read_text())
    remote = json.loads((tmp_path / "dask" / "summary.json").read_text())
    assert local[field] == remote[field]


def test_unreachable_scheduler_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("EPUCK_DASK_CONNECT_TIMEOUT", "2s")
    with pytest.raises(SystemExit, match="cannot reach the Dask scheduler"):
        main(["run", "chain", "--runs", "2", "--generations", "2", "--t-learn", "30s", "--no-progress",
              "--dask", "tcp://127.0.0.1:9", "--out", str(tmp_path)])
