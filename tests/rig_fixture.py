"""The tests' one way to start rig nodes: the launcher's rig plan, run as real processes.

A test names what it changes on the nodes' defaults ({node: {parameter: value}}) and the
topics its probe reads; the plan (skyhook_bringup.rig_plan) then gives the node list,
the start order and the readers every publisher waits for before step 0, exactly as
for the launcher, so no test writes start-up counts or start order by hand.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterable, Mapping
from pathlib import Path

from skyhook_bringup.node_processes import NodeProcess, wait_all
from skyhook_bringup.rig_plan import (
    ANALYSIS,
    CONTROLLER,
    PLANT,
    RECORDER,
    ROAD,
    namespace_remappings,
    plan_rig,
    reader_counts,
)
from skyhook_common.topics import DAMPER_COMMAND

SPECS = {spec.name: spec for spec in (ROAD, PLANT, CONTROLLER, RECORDER, ANALYSIS)}


def plant_summary(log_text: str) -> dict:
    """The plant's closing summary (its last `summary {...}` log line)."""
    return json.loads(log_text.split('summary ')[-1].splitlines()[0])


class Rig:
    """Road, plant and (unless the plant is passive) controller, started as the launcher would.

    Args:
        logs: folder for the nodes' logs and the run's parameter file.
        overrides: {node: {parameter: value}} on the nodes' own defaults.
        readers: topics read by the test from step 0 (a probe): one more reader each for
            their publishers to wait for.
        extra_readers: {topic: readers} for more than one (a test's own controllers).
        record, with_analysis: add the recorder (bag in logs/bag, ready once it matched
            the commands) / the analysis node to the plan.
        only: run only these nodes of the plan (the test stands in for the others, or
            starts them itself); the readers are counted for these nodes.
        namespace: run the rig in this node namespace (/clock remapped inside it), as the
            launcher's --namespace does.
    """

    def __init__(self, logs: Path, overrides: Mapping[str, Mapping] = (),
                 readers: Iterable[str] = (), extra_readers: Mapping[str, int] = (), record: bool = False,
                 with_analysis: bool = False, only: Iterable[str] | None = None, namespace: str = ''):
        self.logs = Path(logs)
        self.namespace = namespace
        self.remappings = namespace_remappings(namespace)
        overrides = {node: dict(values) for node, values in dict(overrides).items()}
        extra = {topic: 1 for topic in readers} | dict(extra_readers)
        self.plan = plan_rig({}, overrides, record=record, with_analysis=with_analysis,
                             extra_readers=extra, bounded=False)
        if only is not None:
            self.plan.nodes = [spec for spec in self.plan.nodes if spec.name in set(only)]
            for node, counts in reader_counts(self.node_names, extra).items():
                for name, count in counts.items():
                    self.plan.params[node][name] = overrides.get(node, {}).get(name, count)
        if 'duration_s' in overrides.get(PLANT.name, {}):
            # A test may stop the plant before the road ends; the plan's default is the road's length.
            self.plan.params[PLANT.name]['duration_s'] = overrides[PLANT.name]['duration_s']
        self.bag = self.logs / 'bag'
        self.ready_file = self.logs / 'recorder.ready'
        if RECORDER.name in self.node_names:
            recorder = self.plan.params[RECORDER.name]
            recorder.setdefault('output', str(self.bag))
            recorder.setdefault('use_sim_time', True)
            recorder.setdefault('ready_file', str(self.ready_file))
            if CONTROLLER.name in self.node_names:
                recorder.setdefault('ready_topics', [DAMPER_COMMAND])
        self.logs.mkdir(parents=True, exist_ok=True)
        self.params_file = self.plan.write(self.logs / 'params.yaml', namespace)
        self.processes: dict[str, NodeProcess] = {}

    @property
    def node_names(self) -> list[str]:
        """The plan's nodes in start order."""
        return [spec.name for spec in self.plan.nodes]

    def start(self, *names: str) -> Rig:
        """Start the named nodes (default: every node of the plan) in the plan's order.

        Road and plant start once the recorder is ready, as in the launcher, so the bag
        holds every step.
        """
        for name in self.node_names:
            if (not names or name in names) and name not in self.processes:
                if name in (ROAD.name, PLANT.name) and RECORDER.name in self.processes:
                    self._wait_for_recorder()
                spec = SPECS[name]
                self.processes[name] = NodeProcess(spec.package, spec.executable, self.logs / f'{name}.log',
                                                   params_files=[self.params_file], node_name=name,
                                                   remappings=self.remappings)
        return self

    def _wait_for_recorder(self, timeout_s: float = 60.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not self.ready_file.exists():
            assert self.processes[RECORDER.name].returncode is None and time.monotonic() < deadline, \
                f'the recorder did not get ready:\n{self.tail()}'
            time.sleep(0.02)

    def __getitem__(self, name: str) -> NodeProcess:
        return self.processes[name]

    def wait_for_plant(self, timeout_s: float = 120.0) -> int:
        """Wait until the plant's run ends; its exit code (asserted to have come)."""
        assert wait_all([self.processes[PLANT.name]], timeout_s=timeout_s), self.tail()
        return self.processes[PLANT.name].returncode

    def summary(self) -> dict:
        """The plant's closing summary."""
        return plant_summary(self.processes[PLANT.name].log_text())

    def stop(self) -> dict:
        """Stop every started node, last started first; {node: exit code}."""
        return {name: self.processes[name].stop(grace_s=30.0 if name == RECORDER.name else 5.0)
                for name in reversed(list(self.processes))}

    def assert_clean_stop(self) -> None:
        """Stop the rig; every node must exit 0."""
        codes = self.stop()
        assert set(codes.values()) == {0}, (codes, self.tail())

    def tail(self, chars: int = 2000) -> str:
        """The end of every started node's log, for an assertion message."""
        return '\n'.join(f'--- {name}\n{process.log_text()[-chars:]}' for name, process in self.processes.items())

    def __enter__(self) -> Rig:
        return self

    def __exit__(self, *_exc) -> None:
        self.stop()
