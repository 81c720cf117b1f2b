"""The same campaign on a real Dask LocalCluster and on the local process pool."""

import subprocess
import sys

import pytest

distributed = pytest.importorskip("dask.distributed")

from test_campaign_crash import assert_same_dataset  # noqa: E402

from fdi.campaign import load_campaign, make_plan, run_campaign  # noqa: E402

FDI = [sys.executable, "-m", "fdi.cli"]

SPEC = """
name = "dask"
scenario = "arm2dof-nominal"
duration = 0.4
seed = 21

[diagnosis]
enabled = false

[faults]
types = ["actuator_bias", "sensor_drift", "collision", "friction"]
joints = [1, 2]
sizes = [0.02, 0.2]
onset = [0.1, 0.2]
duration = 0.1

[nominal]
runs = 3

[split]
test_fraction = 0.5
"""


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
    ) as c:
        yield c


def test_dask_and_local_pool_give_the_same_dataset(cluster, tmp_path):
    spec = tmp_path / "dask.toml"
    spec.write_text(SPEC)
    n = len(make_plan(load_campaign(spec)))
    local = run_campaign(spec, tmp_path / "local", workers=2, batch_size=4, progress=False)
    with distributed.Client(cluster) as client:
        on_dask = run_campaign(
            spec,
            tmp_path / "dask",
            executor=client.get_executor(pure=False),
            batch_size=4,
            progress=False,
        )
        pids = set(client.run(lambda: __import__("os").getpid()).values())
    assert local.ok == on_dask.ok == n and on_dask.failed == 0
    assert on_dask.worker_peak_rss_bytes > 0 and len(pids) == 2
    assert_same_dataset(tmp_path / "local", tmp_path / "dask")


def test_cli_runs_on_a_dask_scheduler_address(cluster, tmp_path):
    spec = tmp_path / "dask.toml"
    spec.write_text(SPEC)
    out = tmp_path / "cli"
    proc = subprocess.run(
        [
            *FDI,
            "campaign",
            "run",
            str(spec),
            "--out",
            str(out),
            "--dask",
            cluster.scheduler_address,
            "--limit",
            "5",
            "--batch-size",
            "2",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "5 runs made (5 ok" in proc.stdout
    assert len(list((out / "runs").glob("*.mcap"))) == 5


def test_an_unreachable_scheduler_is_a_clear_error():
    from fdi.campaign import dask_executor
    from fdi.errors import ConfigError

    with pytest.raises(ConfigError, match="cannot reach the Dask scheduler at 'tcp://127.0.0.1:9'"):
        dask_executor("tcp://127.0.0.1:9", timeout="1s")
