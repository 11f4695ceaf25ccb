"""Tests of the Python package against the command line: the same data give
the same model and the same Monte-Carlo study, to the last bit.

LPVSID_BIN names the `lpvsid` binary (`.ci/run` builds it and sets it)."""

import json
import os
import pathlib
import re
import subprocess

import numpy as np
import pytest

import lpvsid

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = os.environ.get("LPVSID_BIN", str(ROOT / "target" / "release" / "lpvsid"))


def cli(*args):
    out = subprocess.run([BIN, *map(str, args)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out


def read_csv(path):
    """A data CSV as (u, y, mu): samples x channels, columns u*, y*, mu*."""
    with open(path) as f:
        header = f.readline().strip().split(",")
    values = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    pick = lambda p: values[:, [i for i, h in enumerate(header) if re.fullmatch(p + r"\d+", h)]]
    return pick("u"), pick("y"), pick("mu")


def without_timings(record):
    return {k: v for k, v in record.items() if k != "seconds"}


def test_readme_example_runs_as_written():
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Python") :]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert blocks, "the README's Python section has an example"
    exec(compile(blocks[0], "README.md", "exec"), {})


def test_identify_equals_the_command_line_bit_for_bit(tmp_path):
    cli("generate", "--case", "verdult", "--samples", 1000, "--snr", 40, "--seed", 3, "--out", tmp_path)
    u, y, mu = read_csv(tmp_path / "train.csv")
    cli(
        "identify", "--data", tmp_path / "train.csv", "--method", "lpv-pbsid-opt", "--past", 3, "--future", 3,
        "--order", 4, "--reg", "tikhonov:gcv", "--out", tmp_path / "m.json",
    )
    want = json.loads((tmp_path / "m.json").read_text())
    model = lpvsid.identify(u, y, mu, method="lpv-pbsid-opt", past=3, future=3, order=4, regularisation="tikhonov:gcv")
    got = json.loads(model.to_json())
    assert got == want
    # Channels x samples gives the same model.
    again = lpvsid.identify(u.T, y.T, mu.T, method="lpv-pbsid-opt", past=3, future=3, order=4,
                            regularisation="tikhonov:gcv", layout="channels")
    assert again.to_json() == model.to_json()


def test_periodic_identify_equals_the_command_line(tmp_path):
    cli("generate", "--case", "flapping-periodic", "--samples", 3000, "--seed", 2, "--out", tmp_path)
    u, y, mu = read_csv(tmp_path / "train.csv")
    cli("identify", "--data", tmp_path / "train.csv", "--method", "periodic-pbsid-opt", "--past", 6, "--future", 6,
        "--order", 2, "--period", 10, "--out", tmp_path / "m.json")
    model = lpvsid.identify(u, y, mu, method="periodic-pbsid-opt", past=6, future=6, order=2, period=10)
    assert json.loads(model.to_json()) == json.loads((tmp_path / "m.json").read_text())


def test_a_20_run_study_equals_the_command_line(tmp_path):
    cli("montecarlo", "--case", "verdult", "--runs", 20, "--seed", 7, "--out", tmp_path / "r.jsonl")
    want = [json.loads(line) for line in (tmp_path / "r.jsonl").read_text().splitlines()]
    got = lpvsid.montecarlo("verdult", runs=20, seed=7)
    assert len(got) == 20
    assert [without_timings(r) for r in got] == [without_timings(r) for r in want]


def test_fit_then_realise_is_identify():
    d = lpvsid.cases.generate("verdult", samples=800, snr=40, seed=5)
    t = d["train"]
    proj = lpvsid.fit(t["u"], t["y"], t["mu"], past=3, future=3)
    sv = proj.singular_values
    assert sv.shape == (9,) and sv[3] > 10 * sv[4]
    model = json.loads(proj.realise(4).to_json())
    direct = json.loads(lpvsid.identify(t["u"], t["y"], t["mu"], past=3, future=3, order=4).to_json())
    # The same model; only the record of how the order was chosen differs.
    assert (model["method"].pop("order_choice"), direct["method"].pop("order_choice")) == ("largest-gap", "given")
    assert model == direct


def test_model_api():
    d = lpvsid.cases.generate("verdult", samples=1000, snr=40, seed=1)
    t, v = d["train"], d["validation"]
    m = lpvsid.identify(t["u"], t["y"], t["mu"], order=4)
    assert (m.order, m.inputs, m.outputs, m.scheduling) == (4, 2, 3, 4)
    assert m.A.shape == (4, 4, 4) and m.C.shape == (1, 3, 4)
    y_hat = m.simulate(v["u"], v["mu"])
    assert y_hat.shape == v["y"].shape
    assert min(lpvsid.vaf(v["y"], y_hat)) > 99.0  # the thesis's §4.8.1 figure
    one_step = m.predict(v["u"], v["y"], v["mu"])
    assert one_step.shape == v["y"].shape
    a, b, c, dd, k = m.frozen([1.0, 0.0, 0.0, 0.0])
    assert a.shape == (4, 4) and b.shape == (4, 2) and c.shape == (3, 4) and dd.shape == (3, 2) and k.shape == (4, 3)
    # Eigenvalues are basis-free: those of the frozen A.
    key = lambda z: (z.real, z.imag)
    ev = sorted((complex(*z) for z in m.eigenvalues([1.0, 0.0, 0.0, 0.0])), key=key)
    want = sorted(np.linalg.eigvals(a), key=key)
    assert max(abs(x - y) for x, y in zip(ev, want)) < 1e-10
    back = lpvsid.Model.from_json(m.to_json())
    assert back.to_json() == m.to_json()


def test_lti_model_without_scheduling():
    d = lpvsid.cases.generate("verdult", samples=1000, snr=40, seed=1)
    t = d["train"]
    m = lpvsid.identify(t["u"], t["y"], method="lti-pbsid-opt", past=6, future=6, order=4)
    assert m.scheduling == 1
    assert m.simulate(t["u"]).shape == t["y"].shape


def test_errors_are_python_exceptions_with_the_librarys_message():
    d = lpvsid.cases.generate("verdult", samples=400, snr=40, seed=1)
    t = d["train"]
    with pytest.raises(ValueError, match="unknown method 'moesp'"):
        lpvsid.identify(t["u"], t["y"], t["mu"], method="moesp")
    with pytest.raises(ValueError, match=r"invalid `past`: past window p = 0: must be ≥ 1"):
        lpvsid.identify(t["u"], t["y"], t["mu"], past=0)
    with pytest.raises(ValueError, match=r"invalid `regularisation`: applies to the LPV methods"):
        lpvsid.identify(t["u"], t["y"], method="lti-pbsid-opt", regularisation="tikhonov:gcv")
    with pytest.raises(ValueError, match=r"invalid `colour`: unknown parameter"):
        lpvsid.identify(t["u"], t["y"], t["mu"], colour="red")
    with pytest.raises(ValueError, match="complex"):
        lpvsid.identify(t["u"] * 1j, t["y"], t["mu"])
    with pytest.raises(ValueError, match="samples"):
        lpvsid.identify(t["u"][:10], t["y"], t["mu"])
    bad = t["y"].copy()
    bad[17, 1] = np.nan
    with pytest.raises(ValueError, match="not finite|NaN"):
        lpvsid.identify(t["u"], bad, t["mu"])
    with pytest.raises(MemoryError):
        lpvsid.identify(t["u"], t["y"], t["mu"], memory_limit=1024)
