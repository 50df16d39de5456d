"""Shared fixtures of the integration tests: graphs started through scripts/run.sh in unique ROS
domains, watched by probe nodes, always torn down."""
from __future__ import annotations

import sys

import pytest

from asim_experiments.harness import Graph, Probe

# Set on a test's item when one of its phases failed (pytest_runtest_makereport).
FAILED = pytest.StashKey[bool]()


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

    def show_logs(self):
        """The end of each graph's log, on stderr: a failed test's report shows it, and a CI run
        keeps only that report."""
        for g in self.graphs:
            sys.stderr.write(f'--- the log of the graph on domain {g.domain_id}: {g.log_path.name} ---\n'
                             f'{g.excerpt(60)}\n')


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    report = yield
    if report.failed:
        item.stash[FAILED] = True
    return report


@pytest.fixture(scope='module')
def module_graphs(tmp_path_factory):
    """Like graph_factory, shared by the tests of one module."""
    graphs = _Graphs(tmp_path_factory.mktemp('graph'))
    yield graphs
    graphs.close()


@pytest.fixture
def graph_factory(request, tmp_path):
    """Start graphs with graph_factory(*run_sh_args); all are stopped at the end of the test, and
    their logs shown when it failed."""
    graphs = _Graphs(tmp_path)
    yield graphs.start
    graphs.close()
    if request.node.stash.get(FAILED, False):
        graphs.show_logs()
