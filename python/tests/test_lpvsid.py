"""Tests of the Python package against the command line: the same data give
the same model and the same Monte-Carlo study, to the last bit.

LPVSID_BIN names the `lpvsid` binary (`.ci/run` builds it and sets it)."""

import json
import os
import pathlib
import re
import subprocess

from typing import Any, Callable, Dict, List, Tuple

import numpy as np
import numpy.typing as npt
import pytest

import lpvsid

ROOT = pathlib.Path(__file__).resolve().parents[2]
Array = npt.NDArray[np.float64]
BIN = os.environ.get("LPVSID_BIN", str(ROOT / "target" / "release" / "lpvsid"))


def cli(*args: object) -> "subprocess.CompletedProcess[str]":
    out = subprocess.run([BIN, *map(str, args)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out


def read_csv(path: pathlib.Path) -> Tuple[Array, Array, Array]:
    """A data CSV as (u, y, mu): samples x channels, columns u*, y*, mu*."""
    with open(path) as f:
        header = f.readline().strip().split(",")
    values = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)

    def pick(p: str) -> Array:
        return values[:, [i for i, h in enumerate(header) if re.fullmatch(p + r"\d+", h)]]

    return pick("u"), pick("y"), pick("mu")


def without_timings(record: Dict[str, Any]) -> Dict[str, Any]:
    return {k: v for k, v in record.items() if k != "seconds"}


def test_readme_example_runs_as_written() -> None:
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Quick start: Python") :]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert blocks, "the README's Python section has an example"
    exec(compile(blocks[0], "README.md", "exec"), {})


def test_identify_equals_the_command_line_bit_for_bit(tmp_path: pathlib.Path) -> None:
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


def test_refined_identify_equals_the_command_line(tmp_path: pathlib.Path) -> None:
    cli("generate", "--case", "verdult", "--samples", 600, "--snr", 20, "--seed", 8, "--out", tmp_path)
    u, y, mu = read_csv(tmp_path / "train.csv")
    cli(
        "identify", "--data", tmp_path / "train.csv", "--method", "lpv-pbsid-opt", "--past", 2, "--future", 2,
        "--order", 4, "--refine", "pem", "--refine-iterations", 5, "--refine-floor", "1e-6",
        "--out", tmp_path / "m.json",
    )
    want = json.loads((tmp_path / "m.json").read_text())
    model = lpvsid.identify(u, y, mu, method="lpv-pbsid-opt", past=2, future=2, order=4, refine="pem", refine_iterations=5,
                            refine_floor=1e-6)
    got = json.loads(model.to_json())
    assert got == want
    report = got["method"]["refinement"]
    assert report["criterion"] == "pem --refine-floor 1e-6" and report["final_cost"] <= report["start_cost"]
    with pytest.raises(ValueError, match=r"invalid `refine`: 'newton': expected none, pem or oe"):
        lpvsid.identify(u, y, mu, refine="newton")


def test_periodic_identify_equals_the_command_line(tmp_path: pathlib.Path) -> None:
    cli("generate", "--case", "flapping-periodic", "--samples", 3000, "--seed", 2, "--out", tmp_path)
    u, y, mu = read_csv(tmp_path / "train.csv")
    cli("identify", "--data", tmp_path / "train.csv", "--method", "periodic-pbsid-opt", "--past", 6, "--future", 6,
        "--order", 2, "--period", 10, "--out", tmp_path / "m.json")
    model = lpvsid.identify(u, y, mu, method="periodic-pbsid-opt", past=6, future=6, order=2, period=10)
    assert json.loads(model.to_json()) == json.loads((tmp_path / "m.json").read_text())


def test_a_20_run_study_equals_the_command_line(tmp_path: pathlib.Path) -> None:
    cli("montecarlo", "--case", "verdult", "--runs", 20, "--seed", 7, "--out", tmp_path / "r.jsonl")
    want = [json.loads(line) for line in (tmp_path / "r.jsonl").read_text().splitlines()]
    got = lpvsid.montecarlo("verdult", runs=20, seed=7)
    assert len(got) == 20
    assert [without_timings(r) for r in got] == [without_timings(r) for r in want]


def test_fit_then_realise_is_identify() -> None:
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


def test_model_api() -> None:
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
    a, b, c, dd = m.frozen([1.0, 0.0, 0.0, 0.0])
    assert a.shape == (4, 4) and b.shape == (4, 2) and c.shape == (3, 4) and dd.shape == (3, 2)
    assert m.frozen_gain([1.0, 0.0, 0.0, 0.0]).shape == (4, 3)
    # Eigenvalues are basis-free: those of the frozen A.
    key = lambda z: (z.real, z.imag)
    ev = m.eigenvalues([1.0, 0.0, 0.0, 0.0])
    assert ev.dtype == complex and list(ev) == sorted(ev, key=key)
    want = sorted(np.linalg.eigvals(a), key=key)
    assert max(abs(x - y) for x, y in zip(ev, want)) < 1e-10
    back = lpvsid.Model.from_json(m.to_json())
    assert back.to_json() == m.to_json()


def test_initial_state_of_a_record_cut_mid_run() -> None:
    d = lpvsid.cases.generate("verdult", samples=1000, snr=40, seed=1)
    t, v = d["train"], d["validation"]
    m = lpvsid.identify(t["u"], t["y"], t["mu"], order=4)
    u, y, mu = (v[k][300:] for k in ("u", "y", "mu"))
    x0 = m.estimate_initial_state(u, y, mu)
    assert x0.shape == (4,)
    zero = lpvsid.vaf(y, m.simulate(u, mu))
    estimated = lpvsid.vaf(y, m.simulate(u, mu, x0=x0))
    whole = lpvsid.vaf(v["y"], m.simulate(v["u"], v["mu"]))
    # The transient from x0 = 0 is gone: as on the whole record, within the 0.1 points the CLI's test allows.
    assert all(e > z for e, z in zip(estimated, zero))
    assert max(abs(e - w) for e, w in zip(estimated, whole)) < 0.1
    with pytest.raises(ValueError, match="at least 4"):
        m.estimate_initial_state(u[:1], y[:1], mu[:1])


def test_lti_model_without_scheduling() -> None:
    d = lpvsid.cases.generate("verdult", samples=1000, snr=40, seed=1)
    t = d["train"]
    m = lpvsid.identify(t["u"], t["y"], method="lti-pbsid-opt", past=6, future=6, order=4)
    assert m.scheduling == 1
    assert m.simulate(t["u"]).shape == t["y"].shape


def test_errors_are_python_exceptions_with_the_librarys_message() -> None:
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


def _train(tmp_path: pathlib.Path) -> Tuple[Array, Array, Array]:
    cli("generate", "--case", "verdult", "--samples", 800, "--snr", 40, "--seed", 4, "--out", tmp_path)
    return read_csv(tmp_path / "train.csv")


def test_npz_and_mat_identify_to_the_csv_model(tmp_path: pathlib.Path) -> None:
    import scipy.io

    u, y, mu = _train(tmp_path)
    want = lpvsid.identify(u, y, mu, order=4).to_json()
    np.savez(tmp_path / "d.npz", u=u, y=y, mu=mu)
    scipy.io.savemat(tmp_path / "d.mat", {"u": u.T, "y": y.T, "mu": mu.T})
    scipy.io.savemat(tmp_path / "dc.mat", {"u": u, "y": y, "mu": mu}, do_compression=True)
    for name, orient in [("d.npz", "samples × channels"), ("d.mat", "channels × samples"), ("dc.mat", "samples × channels")]:
        d = lpvsid.read_data(tmp_path / name)
        assert orient in d["note"]
        assert lpvsid.identify(d["u"], d["y"], d["mu"], order=4).to_json() == want, name
        # The command line reads the same file to the same model.
        cli("identify", "--data", tmp_path / name, "--method", "lpv-pbsid-opt", "--past", 3, "--future", 3, "--order", 4,
            "--out", tmp_path / (name + ".json"))
        assert json.loads((tmp_path / (name + ".json")).read_text()) == json.loads(want)


def test_npz_table_with_column_names(tmp_path: pathlib.Path) -> None:
    u, y, mu = _train(tmp_path)
    table = np.column_stack([u, y, mu])
    names = np.array(["u1", "u2", "y1", "y2", "y3", "mu1", "mu2", "mu3", "mu4"])
    np.savez(tmp_path / "t.npz", data=table, names=names)
    d = lpvsid.read_data(tmp_path / "t.npz")
    assert "table" in d["note"]
    assert np.array_equal(d["u"], u) and np.array_equal(d["y"], y) and np.array_equal(d["mu"], mu)


def test_exported_model_loads_in_scipy_with_the_toolbox_layout(tmp_path: pathlib.Path) -> None:
    import scipy.io

    u, y, mu = _train(tmp_path)
    m = lpvsid.identify(u, y, mu, order=4)
    m.save(tmp_path / "m.mat")
    got = scipy.io.loadmat(tmp_path / "m.mat")
    n, parts = m.order, m.scheduling
    assert got["A"].shape == (n, n * parts)
    # A = [A1 ... Am]: A(mu) = A (mu kron I_n).
    point = np.array([1.0, 0.3, -0.2, 0.1])
    a_mu = got["A"] @ np.kron(point.reshape(-1, 1), np.eye(n))
    assert np.array_equal(got["A"], np.hstack(list(m.A)))
    assert np.allclose(a_mu, m.frozen(point)[0], rtol=0, atol=1e-12)  # one sum in another order: f64 rounding
    assert int(got["m"][0, 0]) == parts and "A = [A_1 ... A_m]" in str(got["info"][0])
    m.save(tmp_path / "m.npz")
    z = np.load(tmp_path / "m.npz")
    for name in "ABCDK":
        assert np.array_equal(z[name], got[name]), name
    # The command line writes the same bytes.
    m.save(tmp_path / "m.json")
    cli("export", "--model", tmp_path / "m.json", "--to", "mat", "--out", tmp_path / "cli.mat")
    assert (tmp_path / "cli.mat").read_bytes() == (tmp_path / "m.mat").read_bytes()


def test_python_control_export(tmp_path: pathlib.Path) -> None:
    u, y, mu = _train(tmp_path)
    m = lpvsid.identify(u, y, mu, order=4)
    m.save(tmp_path / "pc_model.py")
    import importlib.util

    spec = importlib.util.spec_from_file_location("pc_model", tmp_path / "pc_model.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    point = [1.0, 0.1, 0.2, -0.3]
    for got, want in zip(mod.frozen(point), m.frozen(point)):
        assert np.allclose(got, want, rtol=0, atol=1e-12)  # one sum in another order: f64 rounding
    assert np.allclose(mod.gain(point), m.frozen_gain(point), rtol=0, atol=1e-12)
    control = pytest.importorskip("control")
    ss = m.frozen_statespace(point)
    assert isinstance(ss, control.StateSpace)
    assert np.allclose(sorted(np.abs(ss.poles())), sorted(np.abs(np.linalg.eigvals(m.frozen(point)[0]))))


def test_the_bad_file_catalogue(tmp_path: pathlib.Path) -> None:
    import scipy.io

    y = np.arange(8.0).reshape(8, 1)
    cases: Dict[str, Tuple[Callable[[pathlib.Path], object], str]] = {
        "missing.npz": (lambda p: np.savez(p, u=y), "no array named 'y' (the outputs); the file holds: u"),
        "shape.npz": (lambda p: np.savez(p, u=np.zeros((3, 2)), y=y), "has no side of 8 samples"),
        "complex.npz": (lambda p: np.savez(p, u=y * 1j, y=y), "is a complex array"),
        "integer.npz": (lambda p: np.savez(p, u=np.arange(8).reshape(8, 1), y=y), "is an integer array"),
        "threed.npz": (lambda p: np.savez(p, u=np.zeros((8, 1, 1)), y=y), "3 dimensions"),
        "one.npy": (lambda p: np.save(p, y), "numpy.savez(path, u=u, y=y, mu=mu)"),
        "complex.mat": (lambda p: scipy.io.savemat(p, {"u": y * 1j, "y": y}), "is a complex matrix"),
        "integer.mat": (lambda p: scipy.io.savemat(p, {"u": np.arange(8, dtype=np.int32).reshape(8, 1), "y": y}), "is an int32 matrix"),
        "missing.mat": (lambda p: scipy.io.savemat(p, {"u": y}), "no array named 'y'"),
        "v73.mat": (lambda p: p.write_bytes(b"MATLAB 7.3 MAT-file, Platform: GLNXA64".ljust(512, b" ") + b"\x89HDF\r\n\x1a\n" + b"\0" * 64),
                    "v7.3 (HDF5)"),
    }
    for name, (write, needle) in cases.items():
        path = tmp_path / name
        write(path)
        with pytest.raises(ValueError) as err:
            lpvsid.read_data(path)
        assert needle in str(err.value) and "\n" not in str(err.value), (name, str(err.value))
        # The command line says the same on one line, naming the file.
        out = subprocess.run([BIN, "identify", "--data", path, "--method", "lpv-pbsid-opt", "--past", "2", "--future", "2",
                              "--out", tmp_path / "x.json"], capture_output=True, text=True)
        assert out.returncode == 2 and needle in out.stderr and out.stderr.count("\n") == 1, (name, out.stderr)


def test_the_gil_is_released_during_identification() -> None:
    import threading

    d = lpvsid.cases.generate("verdult", samples=3000, snr=40, seed=1)
    t = d["train"]
    done = threading.Event()
    ticks = 0

    def work() -> None:
        lpvsid.identify(t["u"], t["y"], t["mu"], past=4, future=4, order=4, regularisation="tikhonov:gcv")
        done.set()

    worker = threading.Thread(target=work)
    worker.start()
    while not done.is_set():
        ticks += 1  # pure-Python work: runs only while the identification holds no GIL
    worker.join()
    # With the GIL held, this loop would run only between the switch interval's
    # slices of the worker's bytecode, a few hundred times at most.
    assert ticks > 100_000, ticks


def test_parameters_come_from_the_library_table() -> None:
    params = {p["name"]: p for p in lpvsid.parameters()}
    assert params["nu2"]["default"] == "1e-4" and params["nu2"]["families"] == ["periodic"]
    assert params["regularisation"]["families"] == ["lpv"] and params["regularisation"]["default"] == "none"
    assert "nu2 (periodic; default 1e-4)" in (lpvsid.identify.__doc__ or "")


def test_past_auto_chooses_by_the_held_out_quarter() -> None:
    d = lpvsid.cases.generate("verdult", samples=1000, snr=40, seed=3)
    t, v = d["train"], d["validation"]
    choice = lpvsid.choose_past(t["u"], t["y"], t["mu"], order=4, regularisation="tikhonov:gcv")
    assert [c["past"] for c in choice["candidates"]] == list(range(2, 9))
    assert choice["criterion"] == "held-out simulation VAF"
    best = max(choice["candidates"], key=lambda c: sum(c["vaf"]) / len(c["vaf"]))
    assert (choice["past"], choice["future"]) == (best["past"], best["past"])
    m = lpvsid.identify(t["u"], t["y"], t["mu"], past="auto", future="auto", order=4, regularisation="tikhonov:gcv")
    fixed = lpvsid.identify(t["u"], t["y"], t["mu"], past=choice["past"], future=choice["past"], order=4, regularisation="tikhonov:gcv")
    assert m.to_json() == fixed.to_json()
    with pytest.raises(ValueError, match="`past`"):
        lpvsid.identify(t["u"], t["y"], t["mu"], past="sometimes")


def test_several_experiments_equal_the_command_lines_repeated_data(tmp_path: pathlib.Path) -> None:
    # One record cut into three with 50 samples dropped at each cut: lists
    # of arrays in Python, three --data files on the command line.
    cli("generate", "--case", "verdult", "--samples", 1000, "--snr", 40, "--seed", 4, "--out", tmp_path)
    u, y, mu = read_csv(tmp_path / "train.csv")
    header = (tmp_path / "train.csv").read_text().splitlines()[0]
    cuts = [(0, 300), (350, 650), (700, 1000)]
    files = []
    for k, (a, b) in enumerate(cuts):
        path = tmp_path / f"part{k}.csv"
        rows = (tmp_path / "train.csv").read_text().splitlines()[1 + a : 1 + b]
        path.write_text("\n".join([header, *rows]) + "\n")
        files += ["--data", path]
    cli("identify", *files, "--method", "lpv-pbsid-opt", "--past", 3, "--future", 3, "--order", 4,
        "--reg", "tikhonov:gcv", "--out", tmp_path / "m.json")

    def parts(x: Array) -> List[Array]:
        return [x[a:b] for a, b in cuts]

    model = lpvsid.identify(parts(u), parts(y), parts(mu), past=3, future=3, order=4, regularisation="tikhonov:gcv")
    assert json.loads(model.to_json()) == json.loads((tmp_path / "m.json").read_text())
    # The projection and the window choice take experiments too.
    projection = lpvsid.fit(parts(u), parts(y), parts(mu), regularisation="tikhonov:gcv")
    assert np.array_equal(projection.singular_values, model.singular_values)
    assert lpvsid.choose_past(parts(u), parts(y), parts(mu), order=4)["past"] in range(2, 9)
    with pytest.raises(ValueError, match=r"invalid `mu`: 2 arrays, against 3 experiments in `y`"):
        lpvsid.identify(parts(u), parts(y), parts(mu)[:2])
    with pytest.raises(ValueError, match=r"invalid `u\[1\]`: 1 channels, against 2 in `u\[0\]`"):
        lpvsid.identify([u[:300], u[350:650, :1], u[700:]], parts(y), parts(mu))
    with pytest.raises(ValueError, match=r"experiment 2 is too short: 5 samples, but past window 3 and future window 3 need at least 6"):
        lpvsid.identify([u[:300], u[300:305]], [y[:300], y[300:305]], [mu[:300], mu[300:305]], past=3, future=3)


def test_a_study_on_several_records_equals_the_command_line(tmp_path: pathlib.Path) -> None:
    cli("montecarlo", "--case", "verdult", "--runs", 3, "--samples", 300, "--experiments", 2, "--out", tmp_path / "r.jsonl")
    want = [json.loads(line) for line in (tmp_path / "r.jsonl").read_text().splitlines()]
    got = lpvsid.montecarlo("verdult", runs=3, samples=300, experiments=2)
    assert [r["records"] for r in got] == [2, 2, 2]
    assert [without_timings(r) for r in got] == [without_timings(r) for r in want]
    with pytest.raises(ValueError, match=r"invalid `experiments`: the number of records must be at least 1"):
        lpvsid.montecarlo("verdult", runs=1, experiments=0)


def test_version_is_the_crates() -> None:
    import importlib.metadata

    manifest = (ROOT / "Cargo.toml").read_text()
    section = manifest[manifest.index("[workspace.package]") :]
    version = re.search(r'^version = "([^"]+)"', section, re.M)
    assert version is not None
    assert lpvsid.__version__ == version.group(1)
    assert importlib.metadata.version("lpvsid") == lpvsid.__version__


def test_case_defaults_are_what_a_study_of_the_case_runs() -> None:
    lines = cli("cases").stdout.splitlines()
    assert [line.split()[0] for line in lines] == lpvsid.cases.names()
    for name, line in zip(lpvsid.cases.names(), lines):
        d = lpvsid.cases.defaults(name)
        # The CLI's line says the same defaults.
        assert f"default N = {d['samples']}" in line and d["method"] in line, (name, line)
        assert f"n = {d['order']}" in line, (name, line)
        assert (d["snr"] is None) == ("dB" not in line.split("default N")[1].split(";")[0]), (name, line)
    assert lpvsid.cases.defaults("verdult") == {
        "method": "lpv-pbsid-opt", "past": 3, "future": 3, "order": 4, "period": None, "samples": 1000, "snr": 40.0,
        "description": lpvsid.cases.defaults("verdult")["description"],
    }
    # A one-run study of a case identifies with its defaults.
    for name in ("verdult", "bilinear", "flapping-periodic"):
        d = lpvsid.cases.defaults(name)
        record = lpvsid.montecarlo(name, runs=1, samples=min(d["samples"], 2000))
        assert isinstance(record, list)
        fields = record[0]
        assert fields["method"] == d["method"] and (fields["past"], fields["future"]) == (d["past"], d["future"]), fields
        # n eigenvalues of each local A_i: the order.
        assert len(fields["eigenvalues"][0]) == d["order"], fields
    with pytest.raises(ValueError, match="unknown case 'nope'"):
        lpvsid.cases.defaults("nope")


def test_shards_of_a_study_are_its_records() -> None:
    whole = lpvsid.montecarlo("verdult", runs=7, seed=3, samples=400)
    assert isinstance(whole, list)
    parts = []
    for k in range(3):
        part = lpvsid.montecarlo("verdult", runs=7, seed=3, samples=400, shard=(k, 3))
        assert isinstance(part, list)
        assert [r["run_id"] for r in part] == list(range(k, 7, 3))
        parts += part
    parts.sort(key=lambda r: r["run_id"])
    assert [without_timings(r) for r in parts] == [without_timings(r) for r in whole]
    with pytest.raises(ValueError, match=r"invalid `shard`: 3/3"):
        lpvsid.montecarlo("verdult", runs=7, shard=(3, 3))


def test_the_jupyter_view_shows_the_model() -> None:
    import xml.etree.ElementTree as ET

    d = lpvsid.cases.generate("verdult", samples=600, snr=40, seed=2)
    t = d["train"]
    m = lpvsid.identify(t["u"], t["y"], t["mu"], order=4, regularisation="tikhonov:gcv")
    page = m._repr_html_()
    # Well-formed markup (XHTML-compatible), no external reference.
    root = ET.fromstring(page)
    assert "http" not in page.replace("http://www.w3.org/2000/svg", "")
    cells = {th.text: td.text for tr in root.iter("tr") for th, td in [tuple(tr)]}
    assert cells["order n"] == "4" and cells["inputs r"] == "2" and cells["outputs l"] == "3" and cells["scheduling m"] == "4"
    assert cells["method"] == "lpv-pbsid-opt" and cells["regularisation"] == "tikhonov:gcv"
    assert cells["windows"] == "p = 3, f = 3"
    svg = "{http://www.w3.org/2000/svg}"
    titles = [c.find(svg + "title") for c in root.iter(svg + "circle")]
    points = [t.text or "" for t in titles if t is not None]
    # n eigenvalues of each of the m local matrices, each labelled with its A_i and value.
    assert len(points) == 4 * 4
    for i in range(4):
        key = lambda z: (round(z.real, 3), z.imag)
        shown = sorted((complex(p.split(": ")[1]) for p in points if p.startswith(f"A{i + 1}:")), key=key)
        want = sorted((complex(z) for z in np.linalg.eigvals(m.A[i])), key=key)
        assert len(shown) == 4
        # Printed to 4 significant digits: within 5e-4 relative of the largest.
        scale = max(1.0, max(abs(z) for z in want))
        assert max(abs(a - b) for a, b in zip(shown, want)) < 5e-4 * scale, (shown, want)
    # A case's true system names its source and has no windows.
    truth = ET.fromstring(lpvsid.cases.truth("bilinear")._repr_html_())
    cells = {th.text: td.text for tr in truth.iter("tr") for th, td in [tuple(tr)]}
    assert cells["method"] == "thesis §4.8.3" and "windows" not in cells
    hand = lpvsid.Model.from_json(json.dumps({k: v for k, v in json.loads(m.to_json()).items() if k != "method"}))
    assert "none recorded" in hand._repr_html_()


PUBLIC = [
    "identify", "choose_past", "fit", "vaf", "montecarlo", "read_data", "parameters",
    "cases.names", "cases.defaults", "cases.generate", "cases.truth",
    "Model", "Model.from_json", "Model.to_json", "Model.simulate", "Model.predict", "Model.estimate_initial_state",
    "Model.frozen", "Model.frozen_gain", "Model.eigenvalues", "Model.frozen_statespace", "Model.save",
    "Model.to_mat", "Model.to_npz", "Model.to_python_control", "Model._repr_html_",
    "Model.order", "Model.inputs", "Model.outputs", "Model.scheduling", "Model.A", "Model.B", "Model.C", "Model.D", "Model.K",
    "Model.singular_values", "Projection", "Projection.singular_values", "Projection.realise",
    "partial_gram", "identify_records",
    "PartialGram", "PartialGram.merge", "PartialGram.finish", "PartialGram.records", "PartialGram.columns",
    "PartialGram.to_bytes", "PartialGram.from_bytes",
    "SummedProjection", "SummedProjection.singular_values", "SummedProjection.order", "SummedProjection.records",
    "SummedProjection.output_part", "SummedProjection.output_equation", "SummedProjection.state_part",
    "SummedProjection.model", "SummedProjection.to_bytes", "SummedProjection.from_bytes",
    "PartialLeastSquares", "PartialLeastSquares.merge", "PartialLeastSquares.records",
    "PartialLeastSquares.to_bytes", "PartialLeastSquares.from_bytes",
    "OutputEquation", "OutputEquation.to_bytes", "OutputEquation.from_bytes",
]


def test_every_public_function_has_a_numpydoc_docstring() -> None:
    validate = pytest.importorskip("numpydoc.validate").validate
    # No docstring, no summary, a parameter undocumented or unknown or
    # without a description, no Returns section or one without a description.
    checked = {"GL08", "SS01", "SS03", "PR01", "PR02", "PR07", "RT01", "RT03"}
    problems = {}
    for name in PUBLIC:
        found = [f"{code}: {text}" for code, text in validate("lpvsid." + name)["errors"] if code in checked]
        if found:
            problems[name] = found
    assert not problems, problems
    # Every name of the package's __all__ is in the list.
    listed = {n.split(".")[0] for n in PUBLIC}
    assert {n for n in lpvsid.__all__ if n != "__version__"} <= listed


def test_the_package_under_test_is_the_installed_wheel() -> None:
    # .ci/run installs the wheel into a fresh environment and sets this:
    # the tests must not import the source tree's package by accident.
    if os.environ.get("LPVSID_EXPECT_INSTALLED") != "1":
        pytest.skip("not run against an installed wheel (LPVSID_EXPECT_INSTALLED=1 is .ci/run's)")
    where = pathlib.Path(lpvsid.__file__).resolve()
    assert "site-packages" in where.parts and ROOT not in where.parents, where
