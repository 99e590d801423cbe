"""skyhook-campaign-worker: `dask worker` for campaigns on other hosts.

    skyhook-campaign-worker tcp://SCHEDULER:8786 [--nworkers auto] [any dask worker option]

The same as `dask worker`, with one thread per worker process unless --nthreads is
given (the compiled numerics run one thread per worker) and the workers' malloc
settings of runner.WORKER_ENVIRON.
"""

from __future__ import annotations

import os
import sys


def main(argv=None) -> int:
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    from distributed.cli import dask_worker

    from skyhook_campaign.runner import worker_config
    args = list(sys.argv[1:] if argv is None else argv)
    if not any(a == '--nthreads' or a.startswith('--nthreads=') for a in args):
        args += ['--nthreads', '1']
    with worker_config():
        return dask_worker.main.main(args=args, prog_name='skyhook-campaign-worker', standalone_mode=True)


if __name__ == '__main__':
    sys.exit(main())
