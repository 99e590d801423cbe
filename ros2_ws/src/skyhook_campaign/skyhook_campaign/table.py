"""The campaign's results on disk: one Parquet file per finished chunk, then one sorted table.

Layout of the output folder:

- campaign.yaml: the campaign as given; campaign.json: its fingerprint (a rerun into the
  folder must be the same campaign);
- chunks/<chunk_id>.parquet: the rows of each finished chunk, written (atomically) as it
  finishes, so an interrupted campaign keeps what it computed;
- results.parquet (and results.csv on request): every point once, sorted by point_index
  (grid order), each row its input parameters beside its outputs and `error`.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import yaml

from skyhook_campaign.spec import AXES, Campaign
from skyhook_common.errors import ParameterError

_TYPES = {'f': pa.float64(), 'b': pa.bool_(), 's': pa.string(), 'int': pa.int64(), 'float': pa.float64(),
          'choice': pa.string()}
RESULTS = 'results.parquet'


def schema(campaign: Campaign) -> pa.Schema:
    """Columns of the table: point_index, point_id, the axes, the outputs, error."""
    fields = [pa.field('point_index', pa.int64()), pa.field('point_id', pa.string())]
    fields += [pa.field(a, _TYPES[AXES[a].kind]) for a in AXES]
    fields += [pa.field(c, _TYPES[t]) for c, t in campaign.output_columns().items()]
    fields.append(pa.field('error', pa.string()))
    return pa.schema(fields)


class ResultStore:
    """The output folder of one campaign: chunk files, resume state and the final table."""

    def __init__(self, out, campaign: Campaign):
        self.out = Path(out)
        self.campaign = campaign
        self.schema = schema(campaign)
        self.chunk_dir = self.out / 'chunks'

    def check(self) -> bool:
        """True if the folder holds this campaign, False if none; ParameterError if another."""
        stamp = self.out / 'campaign.json'
        if not stamp.exists():
            return False
        if json.loads(stamp.read_text(encoding='utf-8')).get('fingerprint') != self.campaign.fingerprint():
            raise ParameterError('--out', str(self.out), 'holds the results of another campaign (its axes, '
                                 'compute, settings or vehicle differ): give a new folder')
        return True

    def open(self) -> None:
        """Create the folder, or check it holds this same campaign (ParameterError if not)."""
        if not self.check():
            self.chunk_dir.mkdir(parents=True, exist_ok=True)
            (self.out / 'campaign.json').write_text(
                json.dumps({'name': self.campaign.name, 'fingerprint': self.campaign.fingerprint()}) + '\n',
                encoding='utf-8')
        self.chunk_dir.mkdir(parents=True, exist_ok=True)
        (self.out / 'campaign.yaml').write_text(yaml.safe_dump(self.campaign.source, sort_keys=False),
                                                encoding='utf-8')

    def done_rows(self) -> dict:
        """point_id -> row (as a dict) of every point a chunk file holds."""
        done = {}
        for path in sorted(self.chunk_dir.glob('*.parquet')):
            for row in pq.read_table(path).to_pylist():
                done.setdefault(row['point_id'], row)
        return done

    def write_chunk(self, chunk_id: str, rows: list[dict]) -> None:
        """Write a finished chunk's rows (a second copy of a chunk replaces the first)."""
        table = pa.Table.from_pylist([{name: row.get(name) for name in self.schema.names} for row in rows],
                                     schema=self.schema)
        final = self.chunk_dir / f'{chunk_id}.parquet'
        tmp = final.with_suffix('.parquet.tmp')
        pq.write_table(table, tmp)
        os.replace(tmp, final)

    def drop_points(self, point_ids: set) -> None:
        """Remove the chunk files holding any of point_ids (they are computed again)."""
        for path in sorted(self.chunk_dir.glob('*.parquet')):
            ids = set(pq.read_table(path, columns=['point_id']).column('point_id').to_pylist())
            if ids & point_ids:
                path.unlink()

    def finish(self, csv_too: bool = False) -> pa.Table:
        """Merge the chunk files into results.parquet: each point once, in grid order."""
        rows = sorted(self.done_rows().values(), key=lambda r: r['point_index'])
        table = pa.Table.from_pylist(rows, schema=self.schema)
        tmp = self.out / (RESULTS + '.tmp')
        pq.write_table(table, tmp)
        os.replace(tmp, self.out / RESULTS)
        if csv_too:
            write_csv(self.out / 'results.csv', table)
        return table


def _cell(value):
    if value is None:
        return ''
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ('nan' if math.isnan(value) else repr(value))
    return value


def write_csv(path: Path, table: pa.Table) -> None:
    """The table as CSV (floats as repr: they read back to the same bits)."""
    with open(path, 'w', newline='', encoding='utf-8') as handle:
        writer = csv.writer(handle)
        writer.writerow(table.column_names)
        for row in table.to_pylist():
            writer.writerow([_cell(row[name]) for name in table.column_names])


def read_results(out) -> pa.Table:
    """The final table of an output folder (ParameterError if there is none)."""
    path = Path(out) / RESULTS
    if not path.exists():
        raise ParameterError('--out', str(out), f'holds no {RESULTS}: run the campaign first')
    return pq.read_table(path)
