"""Studies past one machine with Dask: the shards of a study mapped over a
dask.distributed.LocalCluster of 2 worker processes give exactly the
single-process study's records (timings aside), and the guide's recipe
runs as written."""

import os
import pathlib
import re
from typing import Any, Dict, List

import pytest

import lpvsid

ROOT = pathlib.Path(__file__).resolve().parents[2]

if os.environ.get("LPVSID_EXPECT_INSTALLED") == "1":
    # .ci/run installs Dask: there the tests must run, not skip.
    import dask.distributed as distributed
else:
    distributed = pytest.importorskip("dask.distributed")


def without_timings(record: Dict[str, Any]) -> Dict[str, Any]:
    return {k: v for k, v in record.items() if k != "seconds"}


def shard(k: int, n: int, runs: int, seed: int) -> List[Dict[str, Any]]:
    records = lpvsid.montecarlo("verdult", runs=runs, seed=seed, shard=(k, n))
    assert isinstance(records, list)
    return records


def test_a_20_run_study_on_two_workers_is_the_single_process_study() -> None:
    whole = lpvsid.montecarlo("verdult", runs=20, seed=7)
    assert isinstance(whole, list)
    # Worker processes (not threads): the records cross a process boundary
    # as they would between machines.
    # (Dask's constructors are untyped: mypy --strict is told so here.)
    cluster_of_two = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True)  # type: ignore[no-untyped-call]
    with cluster_of_two as cluster, distributed.Client(cluster) as client:  # type: ignore[no-untyped-call]
        futures = client.map(shard, range(5), n=5, runs=20, seed=7)
        parts = client.gather(futures)
        # Both workers took part.
        assert len({w for where in client.who_has(futures).values() for w in where}) == 2
    records = sorted((r for part in parts for r in part), key=lambda r: r["run_id"])
    assert [r["run_id"] for r in records] == list(range(20))
    assert [without_timings(r) for r in records] == [without_timings(r) for r in whole]


def test_the_guides_dask_recipe_runs_as_written() -> None:
    text = (ROOT / "docs" / "guide.md").read_text()
    section = text[text.index("### Studies on Dask") :]
    code = re.findall(r"```python\n(.*?)```", section, re.S)[0]
    scope: Dict[str, Any] = {}
    exec(compile(code, "guide.md", "exec"), scope)
    records = scope["records"]
    assert [r["run_id"] for r in records] == list(range(len(records))) and len(records) == 40
    assert all("vaf" in r for r in records)
