"""lpvsid: predictor-based subspace identification of LTI and LPV
state-space models (PBSID and PBSIDopt; J.W. van Wingerden's thesis, TU
Delft 2008), from Python.

Arrays are samples x channels (python-control's time-series convention);
pass ``layout="channels"`` for channels x samples. 1-D arrays are one
channel. Every identification runs with the GIL released.

>>> import lpvsid
>>> d = lpvsid.cases.generate("verdult", samples=1000, snr=40, seed=1)
>>> model = lpvsid.identify(d["train"]["u"], d["train"]["y"], d["train"]["mu"],
...                         method="lpv-pbsid-opt", past=3, future=3, order=4)
>>> y_hat = model.simulate(d["validation"]["u"], d["validation"]["mu"])
>>> all(v > 99 for v in lpvsid.vaf(d["validation"]["y"], y_hat))
True
"""

import json as _json

import numpy as _np

from . import _lpvsid
from ._lpvsid import Model, Projection

__all__ = ["identify", "choose_past", "fit", "vaf", "montecarlo", "read_data", "parameters", "cases", "Model", "Projection"]

_LAYOUTS = ("samples", "channels")


def _array(x, name, layout, n=None):
    """x as a C-contiguous float64 samples x channels array (None stays None)."""
    if x is None:
        return None
    if layout not in _LAYOUTS:
        raise ValueError(f"invalid `layout`: '{layout}': expected samples or channels")
    a = _np.asarray(x)
    if _np.iscomplexobj(a):
        raise ValueError(f"invalid `{name}`: complex values; lpvsid identifies real models")
    if a.dtype.kind not in "fiub":
        raise ValueError(f"invalid `{name}`: an array of numbers, got dtype {a.dtype}")
    a = a.astype(_np.float64, copy=False)
    if a.ndim == 1:
        a = a.reshape(-1, 1)
    elif a.ndim != 2:
        raise ValueError(f"invalid `{name}`: a 1-D or 2-D array, got {a.ndim} dimensions")
    elif layout == "channels":
        a = a.T
    if n is not None and a.shape[0] != n:
        raise ValueError(f"invalid `{name}`: {a.shape[0]} samples, against {n} in `y`")
    return _np.ascontiguousarray(a)


def _text(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _settings(params):
    return [(k, _text(v)) for k, v in params.items() if v is not None]


def _one(u, y, mu, layout, of=""):
    y = _array(y, "y" + of, layout)
    if y is None:
        raise ValueError(f"invalid `y{of}`: the outputs are required")
    return _array(u, "u" + of, layout, y.shape[0]), y, _array(mu, "mu" + of, layout, y.shape[0])


def _data(u, y, mu, layout):
    """(u, y, mu, lengths): one record (lengths None), or several
    experiments, given as lists of arrays, one after the other with each
    one's number of samples."""
    if not isinstance(y, (list, tuple)):
        if isinstance(u, (list, tuple)) or isinstance(mu, (list, tuple)):
            raise ValueError("invalid `y`: one array, while `u` or `mu` is a list (several experiments need a list of each)")
        return (*_one(u, y, mu, layout), None)
    count = len(y)
    if count == 0:
        raise ValueError("invalid `y`: an empty list of experiments")
    for name, x in (("u", u), ("mu", mu)):
        if x is not None and (not isinstance(x, (list, tuple)) or len(x) != count):
            got = f"{len(x)} arrays" if isinstance(x, (list, tuple)) else "one array"
            raise ValueError(f"invalid `{name}`: {got}, against {count} experiments in `y` (a list of one array per experiment, or None)")
    parts = [_one(u[k] if u is not None else None, y[k], mu[k] if mu is not None else None, layout, f"[{k}]") for k in range(count)]
    join = lambda i: None if parts[0][i] is None else _np.ascontiguousarray(_np.concatenate([p[i] for p in parts]))
    for i, name in ((0, "u"), (1, "y"), (2, "mu")):
        widths = {p[i].shape[1] for p in parts if p[i] is not None}
        if len(widths) > 1:
            first = parts[0][i].shape[1]
            k = next(k for k, p in enumerate(parts) if p[i].shape[1] != first)
            raise ValueError(f"invalid `{name}[{k}]`: {parts[k][i].shape[1]} channels, against {first} in `{name}[0]` (every experiment has the same channels)")
    return join(0), join(1), join(2), [p[1].shape[0] for p in parts]


def identify(u, y, mu=None, method="lpv-pbsid-opt", past=3, future=3, order=None, layout="samples", **params):
    """Identifies a model from inputs u, outputs y and scheduling mu.

    ``method`` is one of lti-pbsid, lti-pbsid-opt, lpv-pbsid, lpv-pbsid-opt,
    periodic-pbsid, periodic-pbsid-opt. ``past="auto"`` chooses p in 2..8 by
    the held-out criterion of ``choose_past`` (``future="auto"``: f = p).
    ``order=None`` takes the largest gap in the singular values. Several
    experiments (records with the same channels) are lists of arrays, one
    per experiment, in u, y and mu: no data window spans two of them.
    Further parameters by name, as the command line
    has them, values as text or numbers (regularisation="tikhonov:gcv",
    structure="B=pv,C=const,D=const,K=pv"); ``parameters()`` lists them. A
    parameter the method does not have is a ValueError naming it. They are:

{parameters}
    """
    u, y, mu, lengths = _data(u, y, mu, layout)
    return _lpvsid.identify(u, y, mu, method, _window(past, "past"), _window(future, "future"), order, _settings(params), lengths)


def _window(value, name):
    if isinstance(value, str) and value == "auto":
        return None
    if isinstance(value, bool) or not isinstance(value, (int, _np.integer)):
        raise ValueError(f"invalid `{name}`: {value!r}: expected a whole number or 'auto'")
    return int(value)


def choose_past(u, y, mu=None, method="lpv-pbsid-opt", future="auto", layout="samples", **params):
    """The past window p in 2..8 chosen from the data, as ``--past auto``.

    Each candidate's model is identified on the first three quarters of the
    record (of each experiment, where u, y and mu are lists of them) and
    scored on the last quarter by the mean VAF of its simulation
    from the estimated initial state (the one-step prediction's where no
    candidate simulates). Returns a dict: ``past``, ``future``,
    ``criterion`` and ``candidates``, a list of dicts ``past``, ``future``,
    ``vaf`` (per output; empty when skipped) and ``note`` (why skipped).
    """
    u, y, mu, lengths = _data(u, y, mu, layout)
    past, fut, criterion, rows = _lpvsid.choose_past(u, y, mu, method, _window(future, "future"), _settings(params), lengths)
    candidates = [{"past": p, "future": f, "vaf": list(v), "note": n} for p, f, v, n in rows]
    return {"past": past, "future": fut, "criterion": criterion, "candidates": candidates}


def _keyword_lines():
    return "\n".join(f"    {n} ({', '.join(f)}; default {d}): {doc}" for n, f, d, doc in _lpvsid.parameters())


def parameters():
    """The keyword parameters of identify, fit and montecarlo: a list of
    dicts with ``name``, ``families`` (of "lti", "lpv", "periodic"),
    ``default`` and ``doc``, from the library's one table of them."""
    return [dict(name=n, families=f, default=d, doc=doc) for n, f, d, doc in _lpvsid.parameters()]


identify.__doc__ = identify.__doc__.replace("{parameters}", _keyword_lines())


def fit(u, y, mu=None, method="lpv-pbsid-opt", past=3, future=3, layout="samples", **params):
    """The projection of an identification: ``.singular_values`` and
    ``.realise(n)`` for any order n, without projecting again. u, y and mu
    may be lists of experiments, as for ``identify``."""
    u, y, mu, lengths = _data(u, y, mu, layout)
    return _lpvsid.fit(u, y, mu, method, past, future, _settings(params), lengths)


def vaf(y, y_hat, layout="samples"):
    """Variance accounted for per output, in percent (max(0, ...) is not taken)."""
    return _lpvsid.vaf(_array(y, "y", layout), _array(y_hat, "y_hat", layout))


def read_data(path, inputs=None, outputs=None, scheduling=None):
    """A data file as the command line reads it: CSV (columns u1.., y1..,
    mu1..), a NumPy .npz archive or a MATLAB .mat (level 5) file with arrays
    u, y, mu (samples x channels or channels x samples, told from the sizes).
    Returns a dict of "u", "y", "mu" arrays (samples x channels) and "note",
    how the arrays were read (None for CSV). ``inputs``, ``outputs`` and
    ``scheduling`` name the CSV columns or the arrays ([] for none)."""
    arrays, note = _lpvsid.read_data(str(path), inputs, outputs, scheduling)
    out = dict(arrays)
    out["note"] = note
    return out


def _frozen_statespace(self, mu):
    """The control.StateSpace of the model frozen at scheduling point mu
    (needs python-control; the sample time is the model's, or True)."""
    import control

    a, b, c, d = self.frozen(list(mu))
    dt = _json.loads(self.to_json()).get("sample_time") or True
    return control.ss(a, b, c, d, dt)


def _save(self, path):
    """Writes the model by the file's extension: .mat (MATLAB, the PBSID
    toolbox's layout A = [A1 ... Am]), .npz (NumPy, the same arrays), .py
    (a python-control module) or .json (lpvsid-model-1)."""
    path = str(path)
    if path.endswith(".mat"):
        data = self.to_mat()
    elif path.endswith(".npz"):
        data = self.to_npz()
    elif path.endswith(".py"):
        data = self.to_python_control().encode()
    elif path.endswith(".json"):
        data = self.to_json().encode()
    else:
        raise ValueError(f"invalid `path`: '{path}': expected a .mat, .npz, .py or .json file")
    with open(path, "wb") as f:
        f.write(data)


def _eigenvalues(self, mu):
    """The eigenvalues of A(mu), a complex array sorted by real then
    imaginary part."""
    return _np.array([complex(re, im) for re, im in self._eigenvalues(list(mu))])


Model.eigenvalues = _eigenvalues
Model.frozen_statespace = _frozen_statespace
Model.save = _save


def _snr(snr):
    if snr is None:
        return None
    if isinstance(snr, str) or snr == float("inf"):
        return "inf" if snr in ("inf", float("inf")) else str(snr)
    return repr(float(snr))


def montecarlo(case, runs, seed=1, samples=None, snr=None, method=None, past=None, future=None, order=None, frame=False, experiments=1, **params):
    """A seeded Monte-Carlo study of a built-in case, as ``lpvsid
    montecarlo`` runs it: runs 0 .. runs-1, each run's data a function of
    (seed, run) only. Returns one record (dict) per run, in run order, with
    the same fields and values as the command line's results file (a
    failed run is a record with an ``error``); ``frame=True`` returns a
    pandas DataFrame instead. ``snr=None`` keeps the case's default, "inf"
    is noise-free. ``experiments=K`` identifies each run on K records of
    ``samples`` samples each, as ``--experiments K``."""
    lines = _lpvsid.montecarlo_lines(case, runs, seed, samples, _snr(snr), method, past, future, order, _settings(params), experiments)
    records = [_json.loads(line) for line in lines]
    if frame:
        import pandas as pd

        return pd.DataFrame.from_records(records)
    return records


class _Cases:
    """The thesis's example systems: ``lpvsid.cases.names()``,
    ``lpvsid.cases.generate(name, samples, snr, seed)``."""

    @staticmethod
    def names():
        return list(_lpvsid.case_names())

    @staticmethod
    def generate(name, samples=None, snr=None, seed=1):
        """The identification and validation data of a case: a dict with
        "train" and "validation", each a dict of "u", "y", "mu" arrays
        (samples x channels); ``snr=None`` keeps the case's default."""
        arrays = dict(_lpvsid.generate(name, samples, _snr(snr), seed))
        out = {}
        for key, a in arrays.items():
            part, signal = key.split(".")
            out.setdefault(part, {})[signal] = a
        return out

    @staticmethod
    def truth(name):
        """The case's true model."""
        return Model.from_json(_lpvsid.case_truth(name))


cases = _Cases()
