"""The sweep backends: a real Dask scheduler on loopback, and what is not one."""

from __future__ import annotations

import pytest
from sweeps import fake_threshold

from fapa.errors import InputError
from fapa.sweep import parse_spec, read_rows, run_sweep
from fapa.sweep.backends import check_address

SPEC = {"scenes": ["empty"], "directions": 2, "times": [4.5], "magnitudes": [1.0, 9.0]}


def test_a_sweep_runs_on_a_dask_cluster_on_loopback(tmp_path):
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=1,
        threads_per_worker=2,
        processes=False,
        host="127.0.0.1",
        protocol="tcp",
        scheduler_port=0,
        dashboard_address="127.0.0.1:0",
        worker_dashboard_address="127.0.0.1:0",
    ) as cluster:
        result = run_sweep(
            parse_spec(SPEC),
            tmp_path / "o",
            scheduler=cluster.scheduler_address,
            runner=fake_threshold,
            scheduler_timeout=30.0,
        )
    assert (result.new_runs, result.lost_runs) == (4, 0)
    assert sorted(r["survived"] for r in read_rows(tmp_path / "o")) == [False, False, True, True]
    assert (tmp_path / "o" / "sweep.json").is_file()


@pytest.mark.parametrize(
    "address",
    [
        "http://127.0.0.1:8786",
        "tcp://127.0.0.1",
        "tcp://:8786",
        "tcp://127.0.0.1:0",
        "tcp://127.0.0.1:99999",
        "tcp://127.0.0.1:8786/x",
        "127.0.0.1:abc",
    ],
)
def test_a_malformed_scheduler_address_is_refused(address):
    with pytest.raises(InputError, match="--scheduler"):
        check_address(address)


def test_a_scheduler_address_without_scheme_is_tcp():
    assert check_address("127.0.0.1:8786") == ("127.0.0.1", 8786)
