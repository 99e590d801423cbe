"""Campaigns on a 2-worker LocalCluster (127.0.0.1): the same table as one process, and a killed worker."""

from __future__ import annotations

import os
import signal

import pyarrow.parquet as pq
import pytest
from distributed import Client

from skyhook_campaign import local_cluster, parse_campaign, run_campaign

SHORT = {'paper_duration_s': 2.0, 'paper_measure_s': 1.0, 'steady_max_duration_s': 10.0,
         'from_rest_duration_s': 2.0, 'replica_duration_s': 1.0, 'replica_measure_s': 0.5}


@pytest.fixture(scope='module')
def client():
    with local_cluster(2) as cluster, Client(cluster) as dask_client:
        yield dask_client


def test_the_cluster_listens_on_loopback_only(client):
    addresses = [client.scheduler.address, *client.scheduler_info()['workers']]
    assert len(addresses) == 3
    assert all(a.startswith('tcp://127.0.0.1:') for a in addresses), addresses


def test_two_workers_give_the_single_process_table_bit_for_bit(client, tmp_path, differences):
    # 2 Hz: no start settles in 2 s, the orbit is found by shooting (LAPACK solves)
    campaign = parse_campaign({
        'axes': {'delay_model': ['force'], 'tau_s': [0.0, 0.05], 'freq_hz': [2.0, 10.6]},
        'compute': ['stability', 'dde_paper', 'replica'], 'settings': {**SHORT, 'chunk_points': 1}})
    alone = run_campaign(campaign, tmp_path / 'alone')
    spread = run_campaign(campaign, tmp_path / 'spread', client=client)
    assert (alone.computed, spread.computed, alone.errors, spread.errors) == (4, 4, 0, 0)
    one, two = (pq.read_table(tmp_path / name / 'results.parquet') for name in ('alone', 'spread'))
    assert one.num_rows == 4 and 'shooting' in one.column('floquet_orbit').to_pylist()
    assert differences(one, two) == []


def test_a_worker_killed_mid_campaign_loses_nothing(client, tmp_path):
    campaign = parse_campaign({
        'axes': {'law': ['skyhook_on_off', 'groundhook_on_off'], 'freq_hz': [3.0, 6.0, 9.0, 12.0, 15.0, 18.0]},
        'compute': ['replica'], 'settings': {**SHORT, 'replica_duration_s': 4.0, 'chunk_points': 1}})
    killed = []

    def kill_a_busy_worker(points_done):
        if killed or points_done < 2:
            return
        processing = client.processing()
        busy = [address for address, keys in processing.items() if keys]
        for address, pid in client.run(os.getpid, workers=busy[:1]).items():
            os.kill(pid, signal.SIGKILL)
            killed.append(processing[address][0])

    summary = run_campaign(campaign, tmp_path, client=client, on_chunk=kill_a_busy_worker)
    assert len(killed) == 1
    # the chunk the worker was computing went back to the queue when the worker was lost
    lost = [t for t in client.story(killed[0]) if t[0] == 'scheduler' and t[2:4] == ('processing', 'released')]
    assert lost and 'worker-cleanup' in lost[0][5]
    rows = pq.read_table(tmp_path / 'results.parquet').to_pylist()
    assert summary.errors == 0 and [r['error'] for r in rows] == [None] * 12
    assert sorted(r['point_index'] for r in rows) == list(range(12))
    assert len({r['point_id'] for r in rows}) == 12
    assert len(list((tmp_path / 'chunks').glob('*.parquet'))) == 12
    assert all(r['replica_stroke_rms_m'] > 0.0 for r in rows)
    assert run_campaign(campaign, tmp_path, client=client).computed == 0
