"""Campaigns of the skyhook rig: grids of numerics and replica runs on Dask, into one table.

- `spec`: the campaign file (keys, checks, points, chunks, point ids);
- `points`: one chunk's evaluation (what a worker runs);
- `table`: the output folder (chunk files, resume, the final Parquet table);
- `runner`: running the missing chunks in this process or on a Dask cluster;
- `plots`: heat maps and curves from the table;
- `cli`: the skyhook-campaign command.
"""

from skyhook_campaign.runner import RunSummary, local_cluster, run_campaign
from skyhook_campaign.spec import Campaign, load_campaign, parse_campaign, point_id
from skyhook_campaign.table import ResultStore, read_results

__all__ = ['Campaign', 'ResultStore', 'RunSummary', 'load_campaign', 'local_cluster', 'parse_campaign', 'point_id',
           'read_results', 'run_campaign']
