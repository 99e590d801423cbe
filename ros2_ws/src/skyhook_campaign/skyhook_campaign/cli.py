"""skyhook-campaign: run a grid of rig computations on Dask, resumable, into one table.

    skyhook-campaign CAMPAIGN.yaml --out DIR [--workers N] [--scheduler tcp://HOST:PORT]
                     [--csv] [--plot] [--plot-only] [--retry-errors]

Default engine: a LocalCluster on 127.0.0.1 with one worker process per core (--workers
N for N; --workers 0 runs in this process, without Dask). --scheduler runs on an
existing cluster (`dask scheduler`, `dask worker` on the hosts, the rig's packages
installed on each). A rerun into the same DIR computes only the missing points. The
file's keys: docs/campaigns.md. A bad campaign file or argument is one line on stderr
naming the key, exit code 2, before any work starts.
"""

from __future__ import annotations

import os
import re
import sys

from skyhook_campaign.spec import load_campaign
from skyhook_common.command_line import OneLineParser
from skyhook_common.errors import EXIT_BAD_PARAMETER, EXIT_RUNTIME_FAILURE, ParameterError

PROG = 'skyhook-campaign'


def build_parser() -> OneLineParser:
    parser = OneLineParser(prog=PROG, description=__doc__.split('\n\n')[0])
    parser.add_argument('campaign', metavar='CAMPAIGN.yaml', help='the campaign file (docs/campaigns.md)')
    parser.add_argument('--out', required=True, help='output folder (a rerun into it resumes)')
    parser.add_argument('--workers', type=int, default=None,
                        help='LocalCluster worker processes (default one per core; 0: in this process, no Dask)')
    parser.add_argument('--scheduler', default=None, help='run on an existing Dask cluster: tcp://HOST:PORT')
    parser.add_argument('--csv', action='store_true', help='also write results.csv')
    parser.add_argument('--plot', action='store_true', help="draw the campaign's plots after the run")
    parser.add_argument('--plot-only', action='store_true', help="only draw the plots from DIR's table")
    parser.add_argument('--retry-errors', action='store_true', help='compute again the points recorded with an error')
    return parser


def _check_args(args) -> None:
    if args.workers is not None and args.workers < 0:
        raise ParameterError('--workers', args.workers, 'must be a whole number >= 0')
    if args.scheduler is not None:
        if args.workers is not None:
            raise ParameterError('--workers', args.workers, 'cannot go with --scheduler (the cluster has its workers)')
        if not re.fullmatch(r'(tcp|tls)://[^\s:/]+:\d+', args.scheduler):
            raise ParameterError('--scheduler', args.scheduler, 'must be tcp://HOST:PORT (or tls://HOST:PORT)')


def _client(args):
    """(client or None, cluster or None) for the arguments."""
    if args.workers == 0 and args.scheduler is None:
        return None, None
    from distributed import Client
    if args.scheduler is not None:
        return Client(args.scheduler, timeout='30s'), None
    from skyhook_campaign.runner import local_cluster
    cluster = local_cluster(args.workers)
    return Client(cluster), cluster


def main(argv=None) -> int:
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    args = build_parser().parse_or_report(argv)
    if args is None:
        return EXIT_BAD_PARAMETER
    from skyhook_campaign import plots
    from skyhook_campaign.runner import run_campaign
    from skyhook_campaign.table import ResultStore, read_results
    try:
        _check_args(args)
        campaign = load_campaign(args.campaign)
        if args.plot_only:
            ResultStore(args.out, campaign).check()
            for path in plots.draw(campaign, read_results(args.out), args.out):
                print(f'{PROG}: wrote {path}')
            return 0
        ResultStore(args.out, campaign).open()
    except ParameterError as err:
        print(f'{PROG}: error: {err}', file=sys.stderr)
        return EXIT_BAD_PARAMETER
    try:
        client, cluster = _client(args)
    except OSError as err:
        print(f'{PROG}: error: cannot reach the scheduler {args.scheduler}: {err}', file=sys.stderr)
        return EXIT_RUNTIME_FAILURE
    try:
        engine = 'this process' if client is None else (
            f'{len(client.scheduler_info()["workers"])} Dask workers at {client.scheduler.address}')
        print(f'{PROG}: {campaign.name}: {len(campaign.points())} points in {len(campaign.chunks())} chunks, '
              f'on {engine}', file=sys.stderr, flush=True)
        summary = run_campaign(campaign, args.out, client=client, progress=True, retry_errors=args.retry_errors)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    table = read_results(args.out)
    if args.csv:
        from skyhook_campaign.table import write_csv
        write_csv(os.path.join(args.out, 'results.csv'), table)
    if args.plot:
        for path in plots.draw(campaign, table, args.out):
            print(f'{PROG}: wrote {path}')
    table_path = os.path.join(args.out, 'results.parquet')
    print(f'{PROG}: {summary.total} points ({summary.skipped} already there, {summary.computed} computed, '
          f'{summary.errors} with an error) in {summary.wall_s:.1f} s; table {table_path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
