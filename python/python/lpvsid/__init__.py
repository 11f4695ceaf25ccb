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

from __future__ import annotations

import copyreg as _copyreg
import functools as _functools
import html as _html
import json as _json
import os as _os
from typing import TYPE_CHECKING, Any, Callable, Dict, Iterable, List, Literal, Optional, Sequence, Tuple, TypeVar, Union, overload


import numpy as _np
import numpy.typing as _npt

from . import _lpvsid
from ._lpvsid import Model, OutputEquation, PartialGram, PartialLeastSquares, Projection, SummedProjection, __version__

if TYPE_CHECKING:
    import pandas

__all__ = [
    "__version__",
    "identify",
    "choose_past",
    "fit",
    "vaf",
    "montecarlo",
    "read_data",
    "parameters",
    "cases",
    "partial_gram",
    "identify_records",
    "Model",
    "Projection",
    "PartialGram",
    "SummedProjection",
    "PartialLeastSquares",
    "OutputEquation",
]

#: A float64 array, as every function returns them.
Array = _npt.NDArray[_np.float64]
#: One record's signal (samples x channels, or one channel as 1-D), or one per experiment.
Signal = Union[_npt.ArrayLike, Sequence[_npt.ArrayLike]]
#: A keyword parameter's value: text or a number, as the command line takes it.
Value = Union[str, int, float, bool, None]

_LAYOUTS = ("samples", "channels")


def _array(x: Any, name: str, layout: str, n: Optional[int] = None) -> Optional[Array]:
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


def _text(value: Value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _settings(params: Dict[str, Value]) -> List[Tuple[str, str]]:
    return [(k, _text(v)) for k, v in params.items() if v is not None]


def _one(u: Any, y: Any, mu: Any, layout: str, of: str = "") -> Tuple[Optional[Array], Array, Optional[Array]]:
    got = _array(y, "y" + of, layout)
    if got is None:
        raise ValueError(f"invalid `y{of}`: the outputs are required")
    return _array(u, "u" + of, layout, got.shape[0]), got, _array(mu, "mu" + of, layout, got.shape[0])


_Prepared = Tuple[Optional[Array], Array, Optional[Array], Optional[List[int]]]


def _data(u: Any, y: Any, mu: Any, layout: str) -> _Prepared:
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
    for i, name in ((0, "u"), (1, "y"), (2, "mu")):
        widths = {a.shape[1] for a in (p[i] for p in parts) if a is not None}
        if len(widths) > 1:
            first = _shape(parts[0][i])[1]
            k = next(k for k, p in enumerate(parts) if _shape(p[i])[1] != first)
            raise ValueError(f"invalid `{name}[{k}]`: {_shape(parts[k][i])[1]} channels, against {first} in `{name}[0]` (every experiment has the same channels)")

    def join(i: int, name: str) -> Optional[Array]:
        arrays = [p[i] for p in parts]
        given = [a for a in arrays if a is not None]
        if not given:
            return None
        if len(given) < len(arrays):
            k = next(k for k, a in enumerate(arrays) if (a is None) != (arrays[0] is None))
            raise ValueError(f"invalid `{name}[{k}]`: {'None' if arrays[k] is None else 'an array'}, while `{name}[0]` is {'None' if arrays[0] is None else 'an array'} (every experiment has the same signals)")
        return _np.ascontiguousarray(_np.concatenate(given))

    y_all = join(1, "y")
    assert y_all is not None  # every experiment has outputs (checked by _one)
    return join(0, "u"), y_all, join(2, "mu"), [p[1].shape[0] for p in parts]


def _shape(a: Optional[Array]) -> Tuple[int, ...]:
    return (0, 0) if a is None else a.shape


def identify(
    u: Signal,
    y: Signal,
    mu: Optional[Signal] = None,
    method: str = "lpv-pbsid-opt",
    past: Union[int, str] = 3,
    future: Union[int, str] = 3,
    order: Optional[int] = None,
    layout: str = "samples",
    **params: Value,
) -> Model:
    """Identify a model from inputs u, outputs y and scheduling mu.

    Parameters
    ----------
    u : array_like or list of array_like
        The inputs, samples x r (or r x samples with ``layout="channels"``);
        a list of arrays for several experiments (records with the same
        channels, no data window spanning two of them).
    y : array_like or list of array_like
        The outputs, samples x l, as u.
    mu : array_like or list of array_like, optional
        The scheduling, samples x m, as u; None for an LTI method.
    method : str, default "lpv-pbsid-opt"
        One of lti-pbsid, lti-pbsid-opt, lpv-pbsid, lpv-pbsid-opt,
        periodic-pbsid, periodic-pbsid-opt.
    past : int or "auto", default 3
        The past window p; "auto" chooses p in 2..8 by the held-out
        criterion of `choose_past`.
    future : int or "auto", default 3
        The future window f; "auto" takes f = p.
    order : int, optional
        The model order n; None takes the largest gap in the singular values.
    layout : {"samples", "channels"}, default "samples"
        Whether the arrays are samples x channels or channels x samples.
    **params : str, int, float or bool
        Further parameters by name, as the command line has them, values as
        text or numbers (``regularisation="tikhonov:gcv"``,
        ``structure="B=pv,C=const,D=const,K=pv"``); `parameters` lists
        them. They are:

{parameters}

    Returns
    -------
    Model
        The identified model, with its provenance.

    Raises
    ------
    ValueError
        Bad data or parameters, or a parameter the method does not have,
        named in the message.
    MemoryError
        A problem the planner estimates above the memory limit.
    """
    uu, yy, mm, lengths = _data(u, y, mu, layout)
    return _lpvsid.identify(uu, yy, mm, method, _window(past, "past"), _window(future, "future"), order, _settings(params), lengths)


def _window(value: Union[int, str], name: str) -> Optional[int]:
    if isinstance(value, str) and value == "auto":
        return None
    if isinstance(value, bool) or not isinstance(value, (int, _np.integer)):
        raise ValueError(f"invalid `{name}`: {value!r}: expected a whole number or 'auto'")
    return int(value)


def choose_past(
    u: Signal,
    y: Signal,
    mu: Optional[Signal] = None,
    method: str = "lpv-pbsid-opt",
    future: Union[int, str] = "auto",
    layout: str = "samples",
    **params: Value,
) -> Dict[str, Any]:
    """Choose the past window p in 2..8 from the data, as ``--past auto``.

    Each candidate's model is identified on the first three quarters of the
    record (of each experiment, where u, y and mu are lists of them) and
    scored on the last quarter by the mean VAF of its simulation from the
    estimated initial state (the one-step prediction's where no candidate
    simulates).

    Parameters
    ----------
    u, y, mu : array_like or list of array_like
        The data, as for `identify`.
    method : str, default "lpv-pbsid-opt"
        The method, as for `identify`.
    future : int or "auto", default "auto"
        The future window; "auto" takes f = p for each candidate.
    layout : {"samples", "channels"}, default "samples"
        As for `identify`.
    **params : str, int, float or bool
        Further parameters by name, as for `identify`.

    Returns
    -------
    dict
        ``past``, ``future``, ``criterion`` and ``candidates``, a list of
        dicts ``past``, ``future``, ``vaf`` (per output; empty when
        skipped) and ``note`` (why skipped).
    """
    uu, yy, mm, lengths = _data(u, y, mu, layout)
    past, fut, criterion, rows = _lpvsid.choose_past(uu, yy, mm, method, _window(future, "future"), _settings(params), lengths)
    candidates = [{"past": p, "future": f, "vaf": list(v), "note": n} for p, f, v, n in rows]
    return {"past": past, "future": fut, "criterion": criterion, "candidates": candidates}


def _keyword_lines() -> str:
    return "\n".join(f"        {n} ({', '.join(f)}; default {d}): {doc}" for n, f, d, doc in _lpvsid.parameters())


def parameters() -> List[Dict[str, Any]]:
    """List the keyword parameters of identify, fit and montecarlo.

    Returns
    -------
    list of dict
        One dict per parameter, with ``name``, ``families`` (of "lti",
        "lpv", "periodic"), ``default`` (as text) and ``doc``, from the
        library's one table of them.
    """
    return [dict(name=n, families=f, default=d, doc=doc) for n, f, d, doc in _lpvsid.parameters()]


identify.__doc__ = (identify.__doc__ or "").replace("{parameters}", _keyword_lines())


def fit(
    u: Signal,
    y: Signal,
    mu: Optional[Signal] = None,
    method: str = "lpv-pbsid-opt",
    past: int = 3,
    future: int = 3,
    layout: str = "samples",
    **params: Value,
) -> Projection:
    """Project once, then realise models of any order.

    Parameters
    ----------
    u, y, mu : array_like or list of array_like
        The data, as for `identify` (lists of arrays for several experiments).
    method : str, default "lpv-pbsid-opt"
        The method, as for `identify`.
    past, future : int, default 3
        The windows p and f.
    layout : {"samples", "channels"}, default "samples"
        As for `identify`.
    **params : str, int, float or bool
        Further parameters by name, as for `identify`.

    Returns
    -------
    Projection
        Its ``singular_values`` and ``realise(n)`` for any order n, without
        projecting again.
    """
    uu, yy, mm, lengths = _data(u, y, mu, layout)
    return _lpvsid.fit(uu, yy, mm, method, past, future, _settings(params), lengths)


def vaf(y: _npt.ArrayLike, y_hat: _npt.ArrayLike, layout: str = "samples") -> List[float]:
    """Variance accounted for per output, in percent (thesis eq. 2.5).

    Parameters
    ----------
    y : array_like
        The measured outputs, samples x l.
    y_hat : array_like
        The model's outputs, the same shape.
    layout : {"samples", "channels"}, default "samples"
        As for `identify`.

    Returns
    -------
    list of float
        One VAF per output; max(0, ...) is not taken, so a model worse than
        zero output scores below 0.
    """
    yy, hh = _array(y, "y", layout), _array(y_hat, "y_hat", layout)
    assert yy is not None and hh is not None
    return _lpvsid.vaf(yy, hh)


def read_data(
    path: Union[str, "_os.PathLike[str]"],
    inputs: Optional[List[str]] = None,
    outputs: Optional[List[str]] = None,
    scheduling: Optional[List[str]] = None,
) -> Dict[str, Any]:
    """Read a data file as the command line reads it.

    Parameters
    ----------
    path : str or path-like
        A CSV file (columns u1.., y1.., mu1..), a NumPy .npz archive or a
        MATLAB .mat (level 5) file with arrays u, y, mu (samples x channels
        or channels x samples, told from the sizes).
    inputs, outputs, scheduling : list of str, optional
        The CSV columns or the arrays to read as each signal ([] for none).

    Returns
    -------
    dict
        "u", "y", "mu" arrays (samples x channels) and "note", how the
        arrays were read (None for CSV).
    """
    arrays, note = _lpvsid.read_data(str(path), inputs, outputs, scheduling)
    out: Dict[str, Any] = dict(arrays)
    out["note"] = note
    return out


def _frozen_statespace(self: Model, mu: Sequence[float]) -> Any:
    """Return the python-control StateSpace of the model frozen at mu.

    Parameters
    ----------
    mu : sequence of float
        The scheduling point, m values.

    Returns
    -------
    control.StateSpace
        A(mu), B(mu), C(mu), D(mu) with the model's sample time (True when
        unknown). Needs python-control.
    """
    import control

    a, b, c, d = self.frozen(list(mu))
    dt = _json.loads(self.to_json()).get("sample_time") or True
    return control.ss(a, b, c, d, dt)


def _save(self: Model, path: Union[str, "_os.PathLike[str]"]) -> None:
    """Write the model in the format its file's extension names.

    Parameters
    ----------
    path : str or path-like
        A .mat file (MATLAB, the PBSID toolbox's layout A = [A1 ... Am]),
        .npz (NumPy, the same arrays), .py (a python-control module) or
        .json (lpvsid-model-1).
    """
    name = str(path)
    if name.endswith(".mat"):
        data = self.to_mat()
    elif name.endswith(".npz"):
        data = self.to_npz()
    elif name.endswith(".py"):
        data = self.to_python_control().encode()
    elif name.endswith(".json"):
        data = self.to_json().encode()
    else:
        raise ValueError(f"invalid `path`: '{name}': expected a .mat, .npz, .py or .json file")
    with open(name, "wb") as f:
        f.write(data)


def _eigenvalues(self: Model, mu: Sequence[float]) -> _npt.NDArray[_np.complex128]:
    """Return the eigenvalues of A(mu).

    Parameters
    ----------
    mu : sequence of float
        The scheduling point, m values.

    Returns
    -------
    numpy.ndarray of complex
        The eigenvalues, sorted by real then imaginary part.
    """
    return _np.array([complex(re, im) for re, im in self._eigenvalues(list(mu))], dtype=_np.complex128)


_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf")


def _eigen_svg(model: Model, size: int = 180) -> str:
    """The eigenvalues of each local A_i (A frozen at mu = e_i) on the unit
    circle, as a small SVG."""
    m = model.scheduling
    points = [_np.linalg.eigvals(model.A[i]) for i in range(m)]
    reach = max([1.0] + [float(_np.max(_np.abs(p))) for p in points if p.size])
    half = size / 2
    scale = (half - 12) / reach

    def at(z: complex) -> Tuple[float, float]:
        return half + scale * z.real, half - scale * z.imag

    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{size}" height="{size + 16 * ((m + 3) // 4)}" '
        f'viewBox="0 0 {size} {size + 16 * ((m + 3) // 4)}" role="img" aria-label="eigenvalues of A_1 .. A_{m}">',
        f'<line x1="0" y1="{half}" x2="{size}" y2="{half}" stroke="#ccc"/>',
        f'<line x1="{half}" y1="0" x2="{half}" y2="{size}" stroke="#ccc"/>',
        f'<circle cx="{half}" cy="{half}" r="{scale:.2f}" fill="none" stroke="#888" stroke-dasharray="3,2"/>',
    ]
    for i, p in enumerate(points):
        colour = _COLOURS[i % len(_COLOURS)]
        for z in p:
            x, y = at(complex(z))
            parts.append(f'<circle cx="{x:.2f}" cy="{y:.2f}" r="3" fill="{colour}" fill-opacity="0.8"><title>A{i + 1}: {complex(z):.4g}</title></circle>')
        lx, ly = 4 + 44 * (i % 4), size + 12 + 16 * (i // 4)
        parts.append(f'<circle cx="{lx + 4}" cy="{ly - 4}" r="3" fill="{colour}"/><text x="{lx + 10}" y="{ly}" font-size="11" font-family="sans-serif">A{i + 1}</text>')
    parts.append("</svg>")
    return "".join(parts)


def _repr_html_(self: Model) -> str:
    """Return the model as HTML, as Jupyter shows it.

    Returns
    -------
    str
        A table of the dimensions, the method and its structure, and the
        eigenvalues of each local A_i as an inline SVG.
    """
    method = _json.loads(self.to_json()).get("method") or {}
    rows: List[Tuple[str, str]] = [
        ("order n", str(self.order)),
        ("inputs r", str(self.inputs)),
        ("outputs l", str(self.outputs)),
        ("scheduling m", str(self.scheduling)),
    ]
    if method:
        rows.append(("method", str(method.get("name"))))
        if method.get("past"):
            rows.append(("windows", f"p = {method.get('past')}, f = {method.get('future')}"))
        for key in ("structure", "regularisation", "route", "period"):
            if method.get(key) is not None:
                rows.append((key, str(method[key])))
    else:
        rows.append(("method", "none recorded (a model built by hand or a case's truth)"))
    cells = "".join(f"<tr><th style='text-align:left'>{_html.escape(k)}</th><td style='text-align:left'>{_html.escape(v)}</td></tr>" for k, v in rows)
    return (
        "<div class='lpvsid-model' style='display:flex;gap:1em;align-items:flex-start'>"
        f"<table><caption style='text-align:left'><b>lpvsid.Model</b></caption>{cells}</table>"
        f"<figure style='margin:0'>{_eigen_svg(self)}<figcaption style='font-size:11px'>eigenvalues of A<sub>i</sub></figcaption></figure>"
        "</div>"
    )


# Methods written in Python, on the extension's class (setattr: mypy sees
# them in the stub).
setattr(Model, "eigenvalues", _eigenvalues)
setattr(Model, "frozen_statespace", _frozen_statespace)
setattr(Model, "save", _save)
setattr(Model, "_repr_html_", _repr_html_)


def _snr(snr: Union[float, str, None]) -> Optional[str]:
    if snr is None:
        return None
    if isinstance(snr, str) or snr == float("inf"):
        return "inf" if snr in ("inf", float("inf")) else str(snr)
    return repr(float(snr))


@overload
def montecarlo(
    case: str,
    runs: int,
    seed: int = ...,
    samples: Optional[int] = ...,
    snr: Union[float, str, None] = ...,
    method: Optional[str] = ...,
    past: Optional[int] = ...,
    future: Optional[int] = ...,
    order: Optional[int] = ...,
    frame: Literal[False] = ...,
    experiments: int = ...,
    shard: Optional[Tuple[int, int]] = ...,
    **params: Value,
) -> List[Dict[str, Any]]: ...
@overload
def montecarlo(
    case: str,
    runs: int,
    seed: int = ...,
    samples: Optional[int] = ...,
    snr: Union[float, str, None] = ...,
    method: Optional[str] = ...,
    past: Optional[int] = ...,
    future: Optional[int] = ...,
    order: Optional[int] = ...,
    *,
    frame: Literal[True],
    experiments: int = ...,
    shard: Optional[Tuple[int, int]] = ...,
    **params: Value,
) -> "pandas.DataFrame": ...
def montecarlo(
    case: str,
    runs: int,
    seed: int = 1,
    samples: Optional[int] = None,
    snr: Union[float, str, None] = None,
    method: Optional[str] = None,
    past: Optional[int] = None,
    future: Optional[int] = None,
    order: Optional[int] = None,
    frame: bool = False,
    experiments: int = 1,
    shard: Optional[Tuple[int, int]] = None,
    **params: Value,
) -> Union[List[Dict[str, Any]], "pandas.DataFrame"]:
    """Run a seeded Monte-Carlo study of a built-in case.

    As ``lpvsid montecarlo`` runs it: runs 0 .. runs-1, each run's data a
    function of (seed, run) only, so any sharding gives the same records.

    Parameters
    ----------
    case : str
        A built-in case (`cases.names`).
    runs : int
        The number of runs of the whole study.
    seed : int, default 1
        The master seed.
    samples : int, optional
        Samples per record; None keeps the case's default.
    snr : float or "inf", optional
        The signal-to-noise ratio in dB; None keeps the case's default,
        "inf" is noise-free.
    method : str, optional
        The method; None keeps the case's default.
    past, future, order : int, optional
        The windows and the order; None keeps the case's defaults.
    frame : bool, default False
        Return a pandas DataFrame instead of a list of dicts.
    experiments : int, default 1
        Identify each run on this many records of ``samples`` samples, as
        ``--experiments``.
    shard : tuple of (int, int), optional
        ``(k, n)``: only the runs with id = k (mod n), as ``--shard k/n``;
        the shards of a study together are its records.
    **params : str, int, float or bool
        Further parameters by name, as for `identify`.

    Returns
    -------
    list of dict or pandas.DataFrame
        One record per run, in run order, with the same fields and values
        as the command line's results file (a failed run is a record with
        an ``error``).
    """
    lines = _lpvsid.montecarlo_lines(case, runs, seed, samples, _snr(snr), method, past, future, order, _settings(params), experiments, shard)
    records: List[Dict[str, Any]] = [_json.loads(line) for line in lines]
    if frame:
        import pandas as pd

        return pd.DataFrame.from_records(records)
    return records


class _Cases:
    """The thesis's example systems.

    ``lpvsid.cases.names()``, ``lpvsid.cases.defaults(name)``,
    ``lpvsid.cases.generate(name, samples, snr, seed)`` and
    ``lpvsid.cases.truth(name)``.
    """

    @staticmethod
    def names() -> List[str]:
        """List the built-in cases.

        Returns
        -------
        list of str
            The names, in the order ``lpvsid cases`` lists them.
        """
        return list(_lpvsid.case_names())

    @staticmethod
    def defaults(name: str) -> Dict[str, Any]:
        """Return a case's defaults, as ``lpvsid cases`` prints them.

        Parameters
        ----------
        name : str
            The case.

        Returns
        -------
        dict
            ``method``, ``past``, ``future``, ``order`` (None: the largest
            gap), ``period`` (None for a non-periodic method), ``samples``,
            ``snr`` (dB; None: noise-free) and ``description``.
        """
        method, past, future, order, period, samples, snr, description = _lpvsid.case_defaults(name)
        return dict(method=method, past=past, future=future, order=order, period=period, samples=samples, snr=snr, description=description)

    @staticmethod
    def generate(name: str, samples: Optional[int] = None, snr: Union[float, str, None] = None, seed: int = 1) -> Dict[str, Dict[str, Array]]:
        """Generate the identification and validation data of a case.

        Parameters
        ----------
        name : str
            The case.
        samples : int, optional
            The record length; None keeps the case's default.
        snr : float or "inf", optional
            The signal-to-noise ratio in dB; None keeps the case's default.
        seed : int, default 1
            The seed of the draw.

        Returns
        -------
        dict
            "train" and "validation", each a dict of "u", "y", "mu" arrays
            (samples x channels).
        """
        arrays = dict(_lpvsid.generate(name, samples, _snr(snr), seed))
        out: Dict[str, Dict[str, Array]] = {}
        for key, a in arrays.items():
            part, signal = key.split(".")
            out.setdefault(part, {})[signal] = a
        return out

    @staticmethod
    def truth(name: str) -> Model:
        """Return the case's true model.

        Parameters
        ----------
        name : str
            The case.

        Returns
        -------
        Model
            The true system (for the smart airfoil, its affine fit).
        """
        return Model.from_json(_lpvsid.case_truth(name))


cases = _Cases()


# The summed identification's parts travel between processes (Dask,
# multiprocessing) as their bytes.
for _part in (PartialGram, SummedProjection, PartialLeastSquares, OutputEquation):
    _copyreg.pickle(_part, lambda part: (type(part).from_bytes, (part.to_bytes(),)))  # type: ignore[attr-defined]


def partial_gram(
    u: _npt.ArrayLike,
    y: _npt.ArrayLike,
    mu: Optional[_npt.ArrayLike] = None,
    method: str = "lpv-pbsid-opt",
    past: int = 3,
    future: int = 3,
    order: Optional[int] = None,
    layout: str = "samples",
    **params: Value,
) -> PartialGram:
    """One record's share of an identification summed over records.

    The primal route's sums over samples: each regression's Gram matrix and
    the state regressor's QR factor. Shares of records computed anywhere
    merge (`PartialGram.merge`) and `PartialGram.finish` gives the
    projection; `identify_records` runs the whole identification this way.

    Parameters
    ----------
    u, y, mu : array_like
        One record (one experiment), samples x channels.
    method : {"lpv-pbsid-opt", "lpv-pbsid"}, default "lpv-pbsid-opt"
        The LPV method.
    past, future : int, default 3
        The windows p and f.
    order : int, optional
        The order n; None takes the largest gap of the summed singular values.
    layout : {"samples", "channels"}, default "samples"
        As for `identify`.
    **params : str, int, float or bool
        Further parameters by name, as for `identify`; scale, offsets,
        refine, selection, form="kernel" and bpdn:cv are refused.

    Returns
    -------
    PartialGram
        The record's share.
    """
    uu, yy, mm = _one(u, y, mu, layout)
    return _lpvsid.partial_gram(uu, yy, mm, method, past, future, order, _settings(params))


_T = TypeVar("_T")
_R = TypeVar("_R")


def _serial_map(f: Callable[[_T], _R], items: Iterable[_T]) -> List[_R]:
    return [f(x) for x in items]


def _record(item: Any) -> Tuple[Any, Any, Any]:
    if isinstance(item, dict):
        return item.get("u"), item["y"], item.get("mu")
    u, y, mu = item
    return u, y, mu


def identify_records(
    records: Sequence[Any],
    method: str = "lpv-pbsid-opt",
    past: int = 3,
    future: int = 3,
    order: Optional[int] = None,
    map: Optional[Callable[[Callable[[Any], Any], Sequence[Any]], Iterable[Any]]] = None,
    load: Optional[Callable[[Any], Any]] = None,
    **params: Value,
) -> Model:
    """Identify one model from records that need not fit one machine.

    Three passes over the records, each a map of a function over them and
    a merge of what it returns, in record order: the shares of the primal
    Gram matrices (`partial_gram`), then of the output equation, then of
    the state equation. Only those shares (a few q x q matrices) come back
    to this process; the records are loaded where `map` runs. Merged in
    record order, the Gram matrices are those of `identify` on the records
    as experiments with ``form="primal"``, and the model is its model to
    rounding.

    Parameters
    ----------
    records : sequence
        The records, or what `load` turns into them (file names, keys).
    method : {"lpv-pbsid-opt", "lpv-pbsid"}, default "lpv-pbsid-opt"
        The LPV method.
    past, future : int, default 3
        The windows p and f.
    order : int, optional
        The order n; None takes the largest gap of the summed singular values.
    map : callable, optional
        ``map(f, records)`` returning ``f`` of each record in order, e.g.
        ``lambda f, xs: client.gather(client.map(f, xs))`` for a Dask
        client; default: one after the other here.
    load : callable, optional
        ``load(record)`` returning ``(u, y, mu)`` or a dict with "u", "y"
        and "mu" (samples x channels), called where `map` runs (e.g.
        `read_data` of a file name); default: the records are such tuples
        or dicts already.
    **params : str, int, float or bool
        Further parameters by name, as for `partial_gram`.

    Returns
    -------
    Model
        The identified model, its route "primal, summed over K records".
    """
    mapper = map or _serial_map
    loader = load or (lambda item: item)
    items = list(records)
    if not items:
        raise ValueError("invalid `records`: no records to identify from")

    def arrays(item: Any) -> Tuple[Optional[Array], Array, Optional[Array]]:
        return _one(*_record(loader(item)), "samples")

    def gram(item: Any) -> PartialGram:
        u, y, mu = arrays(item)
        return _lpvsid.partial_gram(u, y, mu, method, past, future, order, _settings(params))

    total: PartialGram = _functools.reduce(PartialGram.merge, list(mapper(gram, items)))
    projection = total.finish()
    n = projection.order

    def output(item: Any) -> PartialLeastSquares:
        u, y, mu = arrays(item)
        return projection.output_part(u, y, mu, n)

    equation = projection.output_equation(n, _functools.reduce(PartialLeastSquares.merge, list(mapper(output, items))))

    def state(item: Any) -> PartialLeastSquares:
        u, y, mu = arrays(item)
        return projection.state_part(u, y, mu, n, equation)

    return projection.model(n, equation, _functools.reduce(PartialLeastSquares.merge, list(mapper(state, items))))
