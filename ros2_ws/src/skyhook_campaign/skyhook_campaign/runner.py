"""Run a campaign's missing chunks, in this process or on a Dask cluster, writing as they finish.

`run_campaign` skips every chunk whose points the output folder already holds (resume),
hands the rest to Dask (`client.submit` per chunk, `as_completed`) or evaluates them here
(client None), and writes each chunk's rows as soon as it finishes. A chunk lost with
its worker is run again by Dask; the store keeps each point once whatever arrives twice.
A chunk that fails as a whole (for instance a worker killed too often) has its points
recorded with the error; `retry_errors` computes such points again on a rerun.

`local_cluster` is the default engine: one single-threaded worker process per core,
listening on 127.0.0.1 only (its HTTP endpoint too, on a free port). Its workers, and
those `skyhook-campaign-worker` starts on other hosts, keep glibc's malloc thresholds
high (WORKER_ENVIRON): Dask's default (return freed memory to the system at 64 KiB)
makes the numerics' large temporaries fault their pages in again and again.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass

from skyhook_campaign.points import evaluate_chunk
from skyhook_campaign.spec import Campaign
from skyhook_campaign.table import ResultStore


@dataclass
class RunSummary:
    """What a run did: points in the campaign, already there, computed now, with an error."""

    total: int
    skipped: int
    computed: int
    errors: int
    wall_s: float

    @property
    def points_per_s(self) -> float:
        return self.computed / self.wall_s if self.wall_s > 0 else float('nan')


class Progress:
    """A progress line on stderr: points done, rate and ETA (redrawn on a terminal)."""

    def __init__(self, total: int, done: int, stream=None, min_interval_s: float = 1.0):
        self.total, self.done, self.start_done = total, done, done
        self.stream = stream or sys.stderr
        self.start = time.perf_counter()
        self.min_interval_s = min_interval_s
        self._last = -1e9
        self.tty = self.stream.isatty()

    def line(self) -> str:
        elapsed = time.perf_counter() - self.start
        new = self.done - self.start_done
        rate = new / elapsed if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = f'{left / rate:.0f} s' if rate > 0 else '?'
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        return (f'[{"#" * filled}{"." * (width - filled)}] {self.done}/{self.total} points, '
                f'{rate:.2f} points/s, ETA {eta}')

    def advance(self, n: int) -> None:
        self.done += n
        now = time.perf_counter()
        final = self.done >= self.total
        if not final and now - self._last < self.min_interval_s:
            return
        self._last = now
        if self.tty:
            self.stream.write('\r' + self.line() + ('\n' if final else ''))
        else:
            self.stream.write(self.line() + '\n')
        self.stream.flush()


#: environment of the worker processes, set before they start (Dask's distributed.nanny.pre-spawn-environ)
WORKER_ENVIRON = {'MALLOC_TRIM_THRESHOLD_': str(256 << 20), 'MALLOC_MMAP_THRESHOLD_': str(64 << 20)}


def worker_config():
    """A dask.config.set context with WORKER_ENVIRON added to the nannies' pre-spawn environment."""
    import dask
    environ = {**dask.config.get('distributed.nanny.pre-spawn-environ', {}), **WORKER_ENVIRON}
    return dask.config.set({'distributed.nanny.pre-spawn-environ': environ})


def local_cluster(n_workers: int | None = None):
    """A LocalCluster of single-threaded worker processes on 127.0.0.1 (n_workers: default one per core)."""
    from distributed import LocalCluster
    with worker_config():
        return LocalCluster(n_workers=n_workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                            host='127.0.0.1', dashboard_address='127.0.0.1:0', silence_logs=40)


def _job(campaign: Campaign) -> dict:
    return {'compute': list(campaign.compute), 'settings': dict(campaign.settings), 'vehicle': dict(campaign.vehicle)}


def _failed_rows(chunk, err) -> list[dict]:
    text = f'{type(err).__name__}: {err}'
    return [{**p, 'error': text} for p in chunk['points']]


def run_campaign(campaign: Campaign, out, client=None, progress: Progress | bool | None = None,
                 retry_errors: bool = False, on_chunk=None) -> RunSummary:
    """Compute the campaign's missing points into the folder `out`, then write the final table.

    Args:
        campaign: the checked campaign (spec.load_campaign).
        out: output folder (created; a folder of another campaign is a ParameterError).
        client: a distributed.Client, or None to evaluate in this process.
        progress: a Progress, True for one on stderr, or None/False for none.
        retry_errors: compute again the points recorded with an error.
        on_chunk: optional callable(points_done) after each written chunk.
    """
    start = time.perf_counter()
    store = ResultStore(out, campaign)
    store.open()
    done = store.done_rows()
    if retry_errors:
        errored = {pid for pid, row in done.items() if row['error'] is not None}
        if errored:
            store.drop_points(errored)
            done = store.done_rows()
    chunks = campaign.chunks()
    total = sum(len(c['points']) for c in chunks)
    todo = [c for c in chunks if any(p['point_id'] not in done for p in c['points'])]
    skipped = total - sum(len(c['points']) for c in todo)
    if progress is True:
        progress = Progress(total, skipped)
    counts = {'points': skipped, 'errors': 0}

    def finished(chunk, rows):
        store.write_chunk(chunk['chunk_id'], rows)
        counts['points'] += len(rows)
        counts['errors'] += sum(1 for r in rows if r.get('error'))
        if progress:
            progress.advance(len(rows))
        if on_chunk is not None:
            on_chunk(counts['points'])

    job = _job(campaign)
    if client is None:
        for chunk in todo:
            finished(chunk, evaluate_chunk(job, chunk))
    elif todo:
        from distributed import as_completed
        futures = {client.submit(evaluate_chunk, job, chunk, numba_threads=1, key=f'skyhook-chunk-{chunk["chunk_id"]}',
                                 retries=1): chunk for chunk in todo}
        written = set()
        for future in as_completed(futures):
            chunk = futures[future]
            if chunk['chunk_id'] in written:
                continue
            try:
                rows = future.result()
            except Exception as err:
                rows = _failed_rows(chunk, err)
            written.add(chunk['chunk_id'])
            finished(chunk, rows)
            future.release()
    store.finish()
    return RunSummary(total=total, skipped=skipped, computed=total - skipped, errors=counts['errors'],
                      wall_s=time.perf_counter() - start)
