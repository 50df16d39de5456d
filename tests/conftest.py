"""Shared fixtures of the integration tests: graphs started through scripts/run.sh in unique ROS
domains, watched by probe nodes, always torn down."""
from __future__ import annotations

import pytest

from asim_experiments.harness import Graph, Probe


class _Graphs:
    def __init__(self, tmp_path):
        self.tmp_path = tmp_path
        self.graphs: list[Graph] = []
        self.probes: list[Probe] = []

    def start(self, *args: str, domain_id: int | None = None):
        g = Graph(self.tmp_path, *args, domain_id=domain_id)
        self.graphs.append(g)
        p = Probe(g.domain_id)
        self.probes.append(p)
        return g, p

    def close(self):
        for p in self.probes:
            p.close()
        for g in self.graphs:
            g.stop()


@pytest.fixture(scope='module')
def module_graphs(tmp_path_factory):
    """Like graph_factory, shared by the tests of one module."""
    graphs = _Graphs(tmp_path_factory.mktemp('graph'))
    yield graphs
    graphs.close()


@pytest.fixture
def graph_factory(tmp_path):
    """Start graphs with graph_factory(*run_sh_args); all are stopped at the end of the test."""
    graphs = _Graphs(tmp_path)
    yield graphs.start
    graphs.close()
