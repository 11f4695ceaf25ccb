"""Studies past one machine with Dask: the shards of a study mapped over a
dask.distributed.LocalCluster of 2 worker processes give exactly the
single-process study's records (timings aside), and the guide's recipe
runs as written."""

import json
import os
import pathlib
import re
from typing import Any, Dict, List, Set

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


def verdult_record(seed: int) -> Dict[str, Any]:
    # Made where the map runs: on a worker, nothing of it crosses to the driver.
    return lpvsid.cases.generate("verdult", samples=400, snr=40, seed=seed)["train"]


def relative(a: Any, b: Any) -> float:
    import numpy as np

    a, b = np.asarray(a, dtype=float).ravel(), np.asarray(b, dtype=float).ravel()
    d = float(np.linalg.norm(a - b))
    return 0.0 if d == 0.0 else d / float(np.linalg.norm(b))


def test_one_identification_from_8_records_on_two_workers_is_the_one_machine_model() -> None:
    # The three passes map over the records on the cluster; only the shares
    # (a few q x q matrices) come back, merged here in record order, so the
    # Gram matrices are those of every row of the records joined, to the
    # bit. The one machine's primal route drops the rows that are exact
    # combinations of others first (an orthonormal change of basis), so its
    # Gram differs at rounding level, and GCV's flat minimum moves λ by up
    # to ~1e-6 relative under it: 1e-5 relative on the singular values, λ
    # and the simulated validation outputs (basis-free; 5e-7 is seen).
    seeds = list(range(1, 9))
    settings: Dict[str, Any] = dict(method="lpv-pbsid-opt", past=3, future=3, order=4, regularisation="tikhonov:gcv")
    cluster_of_two = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True)  # type: ignore[no-untyped-call]
    with cluster_of_two as cluster, distributed.Client(cluster) as client:  # type: ignore[no-untyped-call]
        used: Set[str] = set()

        def on_cluster(f: Any, items: Any) -> Any:
            futures = client.map(f, items, pure=False)
            out = client.gather(futures)
            used.update(w for where in client.who_has(futures).values() for w in where)
            return out

        summed = lpvsid.identify_records(seeds, map=on_cluster, load=verdult_record, **settings)
    assert len(used) == 2, used
    records = [verdult_record(s) for s in seeds]
    one = lpvsid.identify([r["u"] for r in records], [r["y"] for r in records], [r["mu"] for r in records], form="primal", **settings)
    validation = lpvsid.cases.generate("verdult", samples=1000, snr=40, seed=99)["validation"]

    def sim(m: lpvsid.Model) -> Any:
        return m.simulate(validation["u"], validation["mu"])

    def lam(m: lpvsid.Model) -> List[float]:
        return [s["lambda"] for s in json.loads(m.to_json())["method"]["solves"]]

    errors = (relative(summed.singular_values, one.singular_values), relative(lam(summed), lam(one)), relative(sim(summed), sim(one)))
    print("singular values, λ, simulated outputs: %.2e %.2e %.2e relative" % errors)
    assert max(errors) <= 1e-5, errors
    assert json.loads(summed.to_json())["method"]["route"] == "primal, summed over 8 records"
    # The shares pickle (what the cluster did with them), and a share of
    # another identification does not merge.
    import pickle

    part = lpvsid.partial_gram(records[0]["u"], records[0]["y"], records[0]["mu"], order=4)
    back = pickle.loads(pickle.dumps(part))
    assert back.to_bytes() == part.to_bytes() and back.records == 1
    other = lpvsid.partial_gram(records[1]["u"], records[1]["y"], records[1]["mu"], order=3)
    with pytest.raises(ValueError, match="order is 4 here and 3 there"):
        part.merge(other)
    with pytest.raises(ValueError, match="`scale`"):
        lpvsid.partial_gram(records[0]["u"], records[0]["y"], records[0]["mu"], scale=True)


def test_the_guides_summed_recipe_runs_as_written() -> None:
    text = (ROOT / "docs" / "guide.md").read_text()
    section = text[text.index("### One identification over records on Dask") :]
    code = re.findall(r"```python\n(.*?)```", section, re.S)[0]
    scope: Dict[str, Any] = {}
    exec(compile(code, "guide.md", "exec"), scope)
    model = scope["model"]
    assert model.order == 4 and json.loads(model.to_json())["method"]["route"] == "primal, summed over 8 records"
