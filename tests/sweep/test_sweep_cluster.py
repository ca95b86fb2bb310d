"""``slam2d sweep --address``: a Ray cluster of two nodes on this machine (``ray.cluster_utils``),
joined by the sweep as it would join a multi-machine cluster; tasks land on both nodes."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
import ray
from ray.cluster_utils import Cluster
from typer.testing import CliRunner

from slam2d.cli import app
from slam2d.sweep.results import read_results
from tests.sweep.conftest import office_yaml

pytestmark = pytest.mark.xdist_group("ray-cluster")

runner = CliRunner()
STORE = 100 * 1024 * 1024


@pytest.fixture(scope="module")
def cluster() -> Iterator[Cluster]:
    """A head node and one more node, one CPU each (the workers get one numba thread each)."""
    for k in ("NUMBA_NUM_THREADS", "SLAM2D_THREADS"):
        os.environ.setdefault(k, "1")
    c = Cluster(
        initialize_head=True,
        head_node_args={"num_cpus": 1, "object_store_memory": STORE, "include_dashboard": False},
    )
    c.add_node(num_cpus=1, object_store_memory=STORE)
    c.wait_for_nodes()
    yield c
    if ray.is_initialized():
        ray.shutdown()
    c.shutdown()


def test_a_sweep_joins_a_two_node_cluster_and_uses_both_nodes(
    cluster: Cluster, office: Path, tmp_path: Path
) -> None:
    assert not ray.is_initialized()
    f = tmp_path / "sweep.yaml"
    f.write_text(office_yaml(office, "  graph.node_distance: [0.25, 0.3]"))
    out = tmp_path / "out"
    res = runner.invoke(app, ["sweep", str(f), "--out", str(out), "--address", cluster.address])
    assert res.exit_code == 0, res.output
    assert f"(Ray at {cluster.address})" in res.output
    assert not ray.is_initialized()  # the sweep left the cluster as it found it
    rows = read_results(out)
    assert len(rows) == 4 and {r["status"] for r in rows} == {"ok"}
    nodes = {n.node_id for n in cluster.list_all_nodes()}
    assert {r["worker"] for r in rows} == nodes and len(nodes) == 2
