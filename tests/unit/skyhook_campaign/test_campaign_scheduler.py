"""--scheduler: a campaign on a cluster started as on other hosts (`dask scheduler`, skyhook-campaign-worker).

Both listen on 127.0.0.1 only; the table is the single-process one, bit for bit.
"""

from __future__ import annotations

import socket
import subprocess
import sys

import pyarrow.parquet as pq
import pytest
import yaml
from distributed import Client

from skyhook_campaign import cli, parse_campaign, run_campaign

LOOPBACK = ['--host', '127.0.0.1', '--dashboard-address', '127.0.0.1:0']
CAMPAIGN = {'axes': {'delay_model': ['paper', 'force'], 'tau_s': [0.0, 0.02], 'freq_hz': [2.0, 10.6]},
            'compute': ['averaging', 'dde_paper', 'replica'],
            'settings': {'paper_duration_s': 2.0, 'paper_measure_s': 1.0, 'replica_duration_s': 1.0,
                         'replica_measure_s': 0.5, 'chunk_points': 1}}


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


@pytest.fixture
def scheduler_address(tmp_path):
    address = f'tcp://127.0.0.1:{_free_port()}'
    port = address.rsplit(':', 1)[1]
    logs = [open(tmp_path / name, 'w') for name in ('scheduler.log', 'worker.log')]
    started = [subprocess.Popen([sys.executable, '-m', 'distributed.cli.dask_scheduler', '--port', port, *LOOPBACK],
                                stdout=logs[0], stderr=subprocess.STDOUT)]
    try:
        started.append(subprocess.Popen([sys.executable, '-m', 'skyhook_campaign.worker', address, '--nworkers', '2',
                                         *LOOPBACK], stdout=logs[1], stderr=subprocess.STDOUT))
        with Client(address, timeout='60s') as client:
            client.wait_for_workers(2, timeout=60)
            info = client.scheduler_info()['workers']
            assert all(a.startswith('tcp://127.0.0.1:') for a in info)
            assert [w['nthreads'] for w in info.values()] == [1, 1]
        yield address
    finally:
        for process in reversed(started):
            process.terminate()
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        for log in logs:
            log.close()


def test_a_campaign_on_an_existing_cluster_gives_the_single_process_table(scheduler_address, tmp_path, capsys,
                                                                          differences):
    path = tmp_path / 'c.yaml'
    path.write_text(yaml.safe_dump(CAMPAIGN))
    assert cli.main([str(path), '--out', str(tmp_path / 'cluster'), '--scheduler', scheduler_address]) == 0
    assert f'on 2 Dask workers at {scheduler_address}' in capsys.readouterr().err
    run_campaign(parse_campaign(CAMPAIGN), tmp_path / 'alone')
    cluster, alone = (pq.read_table(tmp_path / name / 'results.parquet') for name in ('cluster', 'alone'))
    assert cluster.num_rows == 8 and cluster.column('error').null_count == 8
    assert differences(cluster, alone) == []
