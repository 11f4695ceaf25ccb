//! The Python module `lpvsid._lpvsid`: thin bindings of the lpvsid library.
//! The Python package `lpvsid` (python/lpvsid/__init__.py) wraps it: it
//! turns arrays into float64 samples × channels, keyword parameters into
//! `(name, text)` pairs, and results into dicts or DataFrames.
//!
//! Every identification runs with the GIL released. Library errors become
//! Python exceptions with the library's one-line message: `ValueError` for
//! bad input and parameters, `MemoryError` for a problem the planner
//! refuses, `OSError` for files, `RuntimeError` for numerical and device
//! failures.

use lpvsid::identify::{Method, Params, Setting};
use lpvsid::{Dataset, Error, LpvModel};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray2};
use pyo3::exceptions::{PyMemoryError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;

/// A library error as the Python exception a caller expects.
fn py_err(e: Error) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::TooBig { .. } => PyMemoryError::new_err(msg),
        Error::Io { .. } => PyOSError::new_err(msg),
        Error::Numerical(_) | Error::LoopDiverged { .. } | Error::Decomposition { .. } | Error::Gpu(_) | Error::GpuUnavailable(_) => {
            PyRuntimeError::new_err(msg)
        }
        _ => PyValueError::new_err(msg),
    }
}

/// A samples × channels array as the library's channels × samples matrix.
fn channels(a: &PyReadonlyArray2<'_, f64>) -> faer::Mat<f64> {
    let v = a.as_array();
    faer::Mat::from_fn(v.ncols(), v.nrows(), |i, k| v[[k, i]])
}

/// A channels × samples matrix as a samples × channels array.
fn samples<'py>(py: Python<'py>, m: faer::MatRef<'_, f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((m.ncols(), m.nrows()), |(k, i)| m[(i, k)]).into_pyarray(py)
}

fn matrix<'py>(py: Python<'py>, m: faer::MatRef<'_, f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// The data set of u (samples × r, or None), y and µ (or None).
fn dataset(
    u: Option<PyReadonlyArray2<'_, f64>>,
    y: &PyReadonlyArray2<'_, f64>,
    mu: Option<PyReadonlyArray2<'_, f64>>,
) -> PyResult<Dataset> {
    let n = y.as_array().nrows();
    let u = u.map_or_else(|| faer::Mat::zeros(0, n), |u| channels(&u));
    Dataset::new(u, channels(y), mu.map(|m| channels(&m))).map_err(py_err)
}

/// The data set of experiments one after the other in u, y and µ, of the
/// given lengths (None: one record), joined so no window spans two.
fn experiments(
    u: Option<PyReadonlyArray2<'_, f64>>,
    y: &PyReadonlyArray2<'_, f64>,
    mu: Option<PyReadonlyArray2<'_, f64>>,
    lengths: Option<Vec<usize>>,
) -> PyResult<Dataset> {
    let whole = dataset(u, y, mu)?;
    let Some(lengths) = lengths else { return Ok(whole) };
    let mut start = 0;
    let mut parts = Vec::with_capacity(lengths.len());
    for len in lengths {
        parts.push(whole.samples_range(start..start + len).map_err(py_err)?);
        start += len;
    }
    Dataset::join(&parts).map_err(py_err)
}

/// Parameters from a method name, windows, an order and `(name, text)` settings.
fn params(method: &str, past: usize, future: usize, order: Option<usize>, settings: Vec<(String, String)>) -> PyResult<Params> {
    let method: Method = method.parse().map_err(py_err)?;
    let mut p = Params::new(method, past, future);
    if let Some(n) = order {
        p.set(Setting::Order(lpvsid::identify::Order::Fixed(n))).map_err(py_err)?;
    }
    apply(&mut p, settings)?;
    Ok(p)
}

/// Sets `(name, text)` settings in the table's order (the structure after
/// bilinear, whose default it keeps for the keys not given).
fn apply(p: &mut Params, settings: Vec<(String, String)>) -> PyResult<()> {
    let settings = settings.iter().map(|(key, value)| Setting::parse(key, value)).collect::<lpvsid::Result<Vec<_>>>();
    p.set_all(settings.map_err(py_err)?).map_err(py_err)
}

/// An identified LPV (or LTI) model.
/// An LPV (or, with m = 1, LTI) state-space model in innovation form.
///
/// x(k+1) = sum_i mu_i(k) (A_i x(k) + B_i u(k) + K_i e(k)),
/// y(k) = sum_i mu_i(k) (C_i x(k) + D_i u(k)) + e(k); a constant matrix is
/// stored once. `lpvsid.identify` returns one, with its provenance.
#[pyclass(name = "Model", module = "lpvsid")]
#[derive(Clone)]
struct PyModel {
    inner: LpvModel,
}

fn parts<'py>(py: Python<'py>, list: &[faer::Mat<f64>]) -> Bound<'py, PyArray3<f64>> {
    let (r, c) = (list[0].nrows(), list[0].ncols());
    numpy::ndarray::Array3::from_shape_fn((list.len(), r, c), |(p, i, j)| list[p][(i, j)]).into_pyarray(py)
}

#[pymethods]
impl PyModel {
    /// Read a model from its JSON text.
    ///
    /// Parameters
    /// ----------
    /// text : str
    ///     The model file's text (schema lpvsid-model-1), as `to_json` or
    ///     `lpvsid identify` writes it.
    ///
    /// Returns
    /// -------
    /// Model
    ///     The model, its provenance included.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        LpvModel::from_json(text).map(|inner| PyModel { inner }).map_err(py_err)
    }

    /// Write the model as JSON text.
    ///
    /// Returns
    /// -------
    /// str
    ///     The model file's text (schema lpvsid-model-1), as `lpvsid
    ///     identify` writes it.
    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    /// The model order n.
    #[getter]
    fn order(&self) -> usize {
        self.inner.order()
    }

    /// The number of inputs r.
    #[getter]
    fn inputs(&self) -> usize {
        self.inner.inputs()
    }

    /// The number of outputs l.
    #[getter]
    fn outputs(&self) -> usize {
        self.inner.outputs()
    }

    /// The number of scheduling channels m (1 for an LTI model).
    #[getter]
    fn scheduling(&self) -> usize {
        self.inner.scheduling()
    }

    /// The local matrices A_i, stacked: an m × n × n array.
    #[getter(A)]
    fn a<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        parts(py, self.inner.a())
    }

    /// The local matrices B_i, stacked: m × n × r (1 × n × r when constant).
    #[getter(B)]
    fn b<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        parts(py, self.inner.b())
    }

    /// The local matrices C_i, stacked: m × l × n (1 × l × n when constant).
    #[getter(C)]
    fn c<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        parts(py, self.inner.c())
    }

    /// The local matrices D_i, stacked: m × l × r (1 × l × r when constant).
    #[getter(D)]
    fn d<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        parts(py, self.inner.d())
    }

    /// The local innovation gains K_i, stacked: m × n × l (1 × n × l when constant).
    #[getter(K)]
    fn k<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        parts(py, self.inner.k())
    }

    /// The singular values the order was chosen from.
    #[getter]
    fn singular_values<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.singular_values.clone())
    }

    /// Simulate the noise-free outputs for inputs u and scheduling mu.
    ///
    /// Parameters
    /// ----------
    /// u : numpy.ndarray
    ///     The inputs, samples × r (float64).
    /// mu : numpy.ndarray, optional
    ///     The scheduling, samples × m (float64); None for an LTI model.
    /// x0 : sequence of float, optional
    ///     The initial state (n values); None starts from zero.
    ///
    /// Returns
    /// -------
    /// numpy.ndarray
    ///     The simulated outputs, samples × l.
    #[pyo3(signature = (u, mu=None, x0=None))]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        u: PyReadonlyArray2<'py, f64>,
        mu: Option<PyReadonlyArray2<'py, f64>>,
        x0: Option<Vec<f64>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        // No outputs are measured: zeros stand in for them.
        let u = channels(&u);
        let y = faer::Mat::zeros(self.inner.outputs(), u.ncols());
        let data = Dataset::new(u, y, mu.map(|m| channels(&m))).map_err(py_err)?;
        let model = &self.inner;
        let out = py.detach(|| model.simulate(&data, x0.as_deref())).map_err(py_err)?;
        Ok(samples(py, out.as_ref()))
    }

    /// Predict the outputs one step ahead from measured data.
    ///
    /// Parameters
    /// ----------
    /// u : numpy.ndarray
    ///     The inputs, samples × r (float64).
    /// y : numpy.ndarray
    ///     The measured outputs, samples × l (float64).
    /// mu : numpy.ndarray, optional
    ///     The scheduling, samples × m (float64); None for an LTI model.
    /// x0 : sequence of float, optional
    ///     The initial state (n values); None starts from zero.
    ///
    /// Returns
    /// -------
    /// numpy.ndarray
    ///     The one-step-ahead predicted outputs, samples × l.
    #[pyo3(signature = (u, y, mu=None, x0=None))]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        u: PyReadonlyArray2<'py, f64>,
        y: PyReadonlyArray2<'py, f64>,
        mu: Option<PyReadonlyArray2<'py, f64>>,
        x0: Option<Vec<f64>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let data = dataset(Some(u), &y, mu)?;
        let model = &self.inner;
        let out = py.detach(|| model.predict(&data, x0.as_deref())).map_err(py_err)?;
        Ok(samples(py, out.as_ref()))
    }

    /// Estimate the initial state that makes the simulation fit y best.
    ///
    /// Least squares on the model's free response over the first samples
    /// (until it has decayed to 1e-12 of its start). Pass it as
    /// `simulate(..., x0=...)` to score a record cut from the middle of a
    /// run without the start-up transient.
    ///
    /// Parameters
    /// ----------
    /// u : numpy.ndarray
    ///     The inputs, samples × r (float64).
    /// y : numpy.ndarray
    ///     The measured outputs, samples × l (float64).
    /// mu : numpy.ndarray, optional
    ///     The scheduling, samples × m (float64); None for an LTI model.
    ///
    /// Returns
    /// -------
    /// numpy.ndarray
    ///     The initial state x̂₀, n values.
    #[pyo3(signature = (u, y, mu=None))]
    fn estimate_initial_state<'py>(
        &self,
        py: Python<'py>,
        u: PyReadonlyArray2<'py, f64>,
        y: PyReadonlyArray2<'py, f64>,
        mu: Option<PyReadonlyArray2<'py, f64>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let data = dataset(Some(u), &y, mu)?;
        let model = &self.inner;
        let e = py.detach(|| model.estimate_initial_state(&data)).map_err(py_err)?;
        Ok(PyArray1::from_vec(py, e.x0))
    }

    /// Freeze the model at a scheduling point.
    ///
    /// Parameters
    /// ----------
    /// mu : sequence of float
    ///     The scheduling point, m values.
    ///
    /// Returns
    /// -------
    /// tuple of numpy.ndarray
    ///     The LTI model's (A, B, C, D) at mu: A(mu) = sum of mu_i A_i, and so on.
    #[allow(clippy::type_complexity)]
    fn frozen<'py>(
        &self,
        py: Python<'py>,
        mu: Vec<f64>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>)> {
        let f = self.inner.frozen(&mu).map_err(py_err)?;
        Ok((matrix(py, f.a.as_ref()), matrix(py, f.b.as_ref()), matrix(py, f.c.as_ref()), matrix(py, f.d.as_ref())))
    }

    /// Return the innovation gain at a scheduling point.
    ///
    /// Parameters
    /// ----------
    /// mu : sequence of float
    ///     The scheduling point, m values.
    ///
    /// Returns
    /// -------
    /// numpy.ndarray
    ///     K(mu), n × l.
    fn frozen_gain<'py>(&self, py: Python<'py>, mu: Vec<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        Ok(matrix(py, self.inner.frozen(&mu).map_err(py_err)?.k.as_ref()))
    }

    /// Return the eigenvalues of A(mu) as (re, im) pairs.
    ///
    /// `Model.eigenvalues` returns them as a complex array.
    ///
    /// Parameters
    /// ----------
    /// mu : sequence of float
    ///     The scheduling point, m values.
    ///
    /// Returns
    /// -------
    /// list of tuple of float
    ///     The eigenvalues, sorted by real then imaginary part.
    fn _eigenvalues(&self, mu: Vec<f64>) -> PyResult<Vec<(f64, f64)>> {
        let f = self.inner.frozen(&mu).map_err(py_err)?;
        Ok(f.eigenvalues().map_err(py_err)?.into_iter().map(|z| (z.re, z.im)).collect())
    }

    /// Write the model as a MATLAB level-5 MAT-file.
    ///
    /// Returns
    /// -------
    /// bytes
    ///     The file's bytes: A = [A1 … Am], B, C, D, K as the PBSID toolbox
    ///     lays them out, with m, r, Ts, u0, y0, info and the provenance.
    fn to_mat<'py>(&self, py: Python<'py>) -> Bound<'py, pyo3::types::PyBytes> {
        pyo3::types::PyBytes::new(py, &self.inner.to_mat())
    }

    /// Write the model as a NumPy .npz archive.
    ///
    /// Returns
    /// -------
    /// bytes
    ///     The archive's bytes, with the MAT-file's arrays.
    fn to_npz<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyBytes>> {
        Ok(pyo3::types::PyBytes::new(py, &self.inner.to_npz().map_err(py_err)?))
    }

    /// Write the model as a Python module for python-control.
    ///
    /// Returns
    /// -------
    /// str
    ///     A module's text with frozen(mu), gain(mu) and frozen_statespace(mu).
    fn to_python_control(&self) -> String {
        self.inner.to_python_control()
    }

    fn __repr__(&self) -> String {
        format!(
            "lpvsid.Model(order={}, inputs={}, outputs={}, scheduling={})",
            self.inner.order(),
            self.inner.inputs(),
            self.inner.outputs(),
            self.inner.scheduling()
        )
    }
}

/// Step 1 of an identification, bound to its data: the singular values of
/// Γ·K·Z0, and models of any order from them.
#[pyclass(name = "Projection", module = "lpvsid")]
struct PyProjection {
    inner: lpvsid::identify::Projection,
}

#[pymethods]
impl PyProjection {
    /// The singular values of Γ·K·Z0, largest first.
    #[getter]
    fn singular_values<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.singular_values().to_vec())
    }

    /// Realise the model of order n.
    ///
    /// Parameters
    /// ----------
    /// n : int
    ///     The order, at most the number of singular values.
    ///
    /// Returns
    /// -------
    /// Model
    ///     The model of order n from this projection.
    fn realise(&self, py: Python<'_>, n: usize) -> PyResult<PyModel> {
        let proj = &self.inner;
        py.detach(|| proj.realise(n)).map(|inner| PyModel { inner }).map_err(py_err)
    }
}

#[pyfunction]
#[pyo3(signature = (u, y, mu, method, past, future, order, settings, lengths=None))]
#[allow(clippy::too_many_arguments)]
fn identify(
    py: Python<'_>,
    u: Option<PyReadonlyArray2<'_, f64>>,
    y: PyReadonlyArray2<'_, f64>,
    mu: Option<PyReadonlyArray2<'_, f64>>,
    method: &str,
    past: Option<usize>,
    future: Option<usize>,
    order: Option<usize>,
    settings: Vec<(String, String)>,
    lengths: Option<Vec<usize>>,
) -> PyResult<PyModel> {
    identify_timed(py, u, y, mu, method, past, future, order, settings, lengths).map(|(model, _)| model)
}

/// [`identify`] with the seconds the library spent inside it (the GIL
/// released), for measuring what the binding adds.
#[pyfunction]
#[pyo3(signature = (u, y, mu, method, past, future, order, settings, lengths=None))]
#[allow(clippy::too_many_arguments)]
fn identify_timed(
    py: Python<'_>,
    u: Option<PyReadonlyArray2<'_, f64>>,
    y: PyReadonlyArray2<'_, f64>,
    mu: Option<PyReadonlyArray2<'_, f64>>,
    method: &str,
    past: Option<usize>,
    future: Option<usize>,
    order: Option<usize>,
    settings: Vec<(String, String)>,
    lengths: Option<Vec<usize>>,
) -> PyResult<(PyModel, f64)> {
    // past None: chosen from the data (`past="auto"`), with f = p where future is None too.
    let first = past.unwrap_or_else(|| lpvsid::identify::placeholder_past(future));
    let mut p = params(method, first, future.unwrap_or(first), order, settings)?;
    let data = experiments(u, &y, mu, lengths)?;
    let (id, secs) = py.detach(|| {
        let t = std::time::Instant::now();
        let id = (|| {
            if past.is_none() {
                let candidates: Vec<usize> = lpvsid::identify::AUTO_PAST.collect();
                lpvsid::identify::choose_past(&data, &p, &candidates, future)?.apply(&mut p);
            }
            lpvsid::identify::identify(&data, &p)
        })();
        (id, t.elapsed().as_secs_f64())
    });
    Ok((PyModel { inner: id.map_err(py_err)?.model }, secs))
}

/// The past window by the held-out criterion of `--past auto`: (p, f,
/// criterion, [(p, f, VAF per output, note)]).
#[pyfunction]
#[pyo3(signature = (u, y, mu, method, future, settings, lengths=None))]
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
fn choose_past(
    py: Python<'_>,
    u: Option<PyReadonlyArray2<'_, f64>>,
    y: PyReadonlyArray2<'_, f64>,
    mu: Option<PyReadonlyArray2<'_, f64>>,
    method: &str,
    future: Option<usize>,
    settings: Vec<(String, String)>,
    lengths: Option<Vec<usize>>,
) -> PyResult<(usize, usize, String, Vec<(usize, usize, Vec<f64>, Option<String>)>)> {
    let first = lpvsid::identify::placeholder_past(future);
    let p = params(method, first, future.unwrap_or(first), None, settings)?;
    let data = experiments(u, &y, mu, lengths)?;
    let candidates: Vec<usize> = lpvsid::identify::AUTO_PAST.collect();
    let c = py.detach(|| lpvsid::identify::choose_past(&data, &p, &candidates, future)).map_err(py_err)?;
    let rows = c.candidates.into_iter().map(|k| (k.past, k.future, k.vaf, k.note)).collect();
    Ok((c.past, c.future, c.criterion.to_string(), rows))
}

#[pyfunction]
#[pyo3(signature = (u, y, mu, method, past, future, settings, lengths=None))]
#[allow(clippy::too_many_arguments)]
fn fit(
    py: Python<'_>,
    u: Option<PyReadonlyArray2<'_, f64>>,
    y: PyReadonlyArray2<'_, f64>,
    mu: Option<PyReadonlyArray2<'_, f64>>,
    method: &str,
    past: usize,
    future: usize,
    settings: Vec<(String, String)>,
    lengths: Option<Vec<usize>>,
) -> PyResult<PyProjection> {
    let p = params(method, past, future, None, settings)?;
    let data = experiments(u, &y, mu, lengths)?;
    let proj = py.detach(|| lpvsid::fit(&data, &p)).map_err(py_err)?;
    Ok(PyProjection { inner: proj })
}

/// VAF per output (thesis eq. 2.5), in percent.
#[pyfunction]
fn vaf(y: PyReadonlyArray2<'_, f64>, y_hat: PyReadonlyArray2<'_, f64>) -> PyResult<Vec<f64>> {
    lpvsid::score::vaf(channels(&y).as_ref(), channels(&y_hat).as_ref()).map_err(py_err)
}

/// The results-file lines of a Monte-Carlo study, as `lpvsid montecarlo`
/// writes them: runs `0..runs` of `case` with master seed `seed`, or of
/// them shard `(k, n)`'s, ids ≡ k (mod n), as `--shard K/N`.
#[pyfunction]
#[pyo3(signature = (case, runs, seed, samples, snr, method, past, future, order, settings, experiments=1, shard=None))]
#[allow(clippy::too_many_arguments)]
fn montecarlo_lines(
    py: Python<'_>,
    case: &str,
    runs: u64,
    seed: u64,
    samples: Option<usize>,
    snr: Option<String>,
    method: Option<&str>,
    past: Option<usize>,
    future: Option<usize>,
    order: Option<usize>,
    settings: Vec<(String, String)>,
    experiments: usize,
    shard: Option<(u64, u64)>,
) -> PyResult<Vec<String>> {
    use lpvsid::study::Case;
    let case: Case = case.parse().map_err(py_err)?;
    let (n0, snr0) = case.default_experiment();
    let snr = match snr.as_deref() {
        None => snr0,
        Some("inf") => None,
        Some(v) => Some(
            v.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| PyValueError::new_err(format!("invalid `snr`: '{v}': a number of dB or 'inf'")))?,
        ),
    };
    let mut p = case.default_params();
    if let Some(m) = method {
        p = p.with_method(m.parse().map_err(py_err)?);
    }
    let w = p.windows_mut();
    w.past = past.unwrap_or(w.past);
    w.future = future.unwrap_or(w.future);
    if let Some(n) = order {
        p.set(Setting::Order(lpvsid::identify::Order::Fixed(n))).map_err(py_err)?;
    }
    apply(&mut p, settings)?;
    lpvsid::identify::ParamGuard::check(&p).map_err(py_err)?;
    let samples = samples.unwrap_or(n0);
    if experiments == 0 {
        return Err(PyValueError::new_err("invalid `experiments`: the number of records must be at least 1"));
    }
    let ids: Vec<u64> = match shard {
        None => (0..runs).collect(),
        Some((k, n)) => lpvsid::study::shard_ids(runs, k, n).map_err(py_err)?,
    };
    let study = lpvsid::study::StudyId { case: case.name(), master_seed: seed };
    // As `lpvsid montecarlo`: the runs are the parallel work, each run's
    // linear algebra sequential, so the results do not depend on the core count.
    let lines = py.detach(|| {
        let before = faer::get_global_parallelism();
        faer::set_global_parallelism(faer::Par::Seq);
        let lines = lpvsid::study::run_lines(study, &ids, &|id| lpvsid::study::run_one(case, seed, id, samples, experiments, snr, &p));
        faer::set_global_parallelism(before);
        lines
    });
    Ok(lines)
}

/// A built-in case's experiment: identification and validation arrays and
/// the true model's JSON.
#[pyfunction]
#[pyo3(signature = (name, samples, snr, seed))]
fn generate<'py>(
    py: Python<'py>,
    name: &str,
    samples: Option<usize>,
    snr: Option<String>,
    seed: u64,
) -> PyResult<Vec<(String, Bound<'py, PyArray2<f64>>)>> {
    use lpvsid::study::Case;
    let case: Case = name.parse().map_err(py_err)?;
    let (n0, snr0) = case.default_experiment();
    let snr = match snr.as_deref() {
        None => snr0,
        Some("inf") => None,
        Some(v) => Some(
            v.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| PyValueError::new_err(format!("invalid `snr`: '{v}': a number of dB or 'inf'")))?,
        ),
    };
    let exp = py.detach(|| case.generate(samples.unwrap_or(n0), snr, seed)).map_err(py_err)?;
    let mut out = Vec::new();
    for (set, d) in [("train", &exp.train), ("validation", &exp.validation)] {
        out.push((format!("{set}.u"), samples_of(py, d.u())));
        out.push((format!("{set}.y"), samples_of(py, d.y())));
        out.push((format!("{set}.mu"), samples_of(py, d.mu())));
    }
    Ok(out)
}

fn samples_of<'py>(py: Python<'py>, m: faer::MatRef<'_, f64>) -> Bound<'py, PyArray2<f64>> {
    samples(py, m)
}

/// The true model of a built-in case, as JSON.
#[pyfunction]
fn case_truth(name: &str) -> PyResult<String> {
    let case: lpvsid::study::Case = name.parse().map_err(py_err)?;
    let exp = case.generate(case.default_experiment().0.min(2000), None, 1).map_err(py_err)?;
    Ok(exp.truth.to_json())
}

/// Named arrays, as a data file's columns come back to Python.
type NamedArrays<'py> = Vec<(String, Bound<'py, PyArray2<f64>>)>;

/// A data file (CSV, NumPy .npz, MATLAB .mat) as (name, samples × channels
/// array) pairs and the note on how arrays were read.
#[pyfunction]
#[pyo3(signature = (path, inputs, outputs, scheduling))]
fn read_data<'py>(
    py: Python<'py>,
    path: std::path::PathBuf,
    inputs: Option<Vec<String>>,
    outputs: Option<Vec<String>>,
    scheduling: Option<Vec<String>>,
) -> PyResult<(NamedArrays<'py>, Option<String>)> {
    let columns = lpvsid::data::CsvColumns { inputs, outputs, scheduling, outputs_optional: false };
    let (load, note) = py.detach(|| Dataset::read_file(&path, &columns)).map_err(py_err)?;
    let d = &load.data;
    Ok((vec![("u".into(), samples(py, d.u())), ("y".into(), samples(py, d.y())), ("mu".into(), samples(py, d.mu()))], note))
}

/// The parameters `identify`, `fit` and `montecarlo` take by keyword, from
/// the library's table: (keyword, families, default, doc line) each.
#[pyfunction]
fn parameters() -> Vec<(&'static str, Vec<&'static str>, String, &'static str)> {
    use lpvsid::identify::FamilyName;
    let family = |f: &FamilyName| match f {
        FamilyName::Lti => "lti",
        FamilyName::Lpv => "lpv",
        FamilyName::Periodic => "periodic",
    };
    lpvsid::identify::PARAMETERS.iter().map(|p| (p.name, p.families.iter().map(family).collect(), (p.default)(), p.doc.trim())).collect()
}

/// The names of the built-in cases.
#[pyfunction]
fn case_names() -> Vec<&'static str> {
    lpvsid::study::Case::ALL.iter().map(|c| c.name()).collect()
}

/// A built-in case's defaults, as `lpvsid cases` prints them: (method,
/// past, future, order or None for the largest gap, period or None,
/// samples, SNR in dB or None for noise-free, the one-line description).
#[pyfunction]
#[allow(clippy::type_complexity)]
fn case_defaults(name: &str) -> PyResult<(String, usize, usize, Option<usize>, Option<usize>, usize, Option<f64>, &'static str)> {
    use lpvsid::identify::Order;
    let case: lpvsid::study::Case = name.parse().map_err(py_err)?;
    let p = case.default_params();
    let (samples, snr) = case.default_experiment();
    let period = match &p {
        Params::Periodic(q) => q.period,
        _ => None,
    };
    let order = match p.windows().order {
        Order::Fixed(n) => Some(n),
        Order::LargestGap => None,
    };
    let w = p.windows();
    Ok((p.method().to_string(), w.past, w.future, order, period, samples, snr, case.description()))
}

use lpvsid::identify::summed;

/// One record's share of an identification summed over records: its
/// regressions' Gram matrices and its state regressor's QR factor.
///
/// `lpvsid.partial_gram` makes one; shares merge (`merge`) in any number
/// and `finish` turns the merged share into a `SummedProjection`. They
/// pickle (through `to_bytes`), so they travel between processes.
#[pyclass(name = "PartialGram", module = "lpvsid")]
#[derive(Clone)]
struct PyPartialGram {
    inner: summed::PartialGram,
}

#[pymethods]
impl PyPartialGram {
    /// Merge another share into a new one.
    ///
    /// Parameters
    /// ----------
    /// other : PartialGram
    ///     A share of the same identification (the same method, windows,
    ///     order, structure, regularisation and channels).
    ///
    /// Returns
    /// -------
    /// PartialGram
    ///     The sum of the two. Merged in record order, the Gram matrices are
    ///     those of every regressor row of the records joined, to the bit.
    fn merge(&self, py: Python<'_>, other: &PyPartialGram) -> PyResult<PyPartialGram> {
        let mut inner = self.inner.clone();
        py.detach(|| inner.merge(&other.inner)).map_err(py_err)?;
        Ok(PyPartialGram { inner })
    }

    /// The number of records merged into this share.
    #[getter]
    fn records(&self) -> usize {
        self.inner.records()
    }

    /// The regression columns summed (every record's whole windows).
    #[getter]
    fn columns(&self) -> usize {
        self.inner.columns()
    }

    /// Solve the regressions over every merged record and project.
    ///
    /// Returns
    /// -------
    /// SummedProjection
    ///     The singular values of Γ·K·Z0 and what the states need.
    fn finish(&self, py: Python<'_>) -> PyResult<PySummedProjection> {
        let inner = &self.inner;
        py.detach(|| inner.finish()).map(|inner| PySummedProjection { inner }).map_err(py_err)
    }

    /// Write the share as bytes.
    ///
    /// Returns
    /// -------
    /// bytes
    ///     A versioned binary form that `from_bytes` reads back.
    fn to_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, pyo3::types::PyBytes> {
        pyo3::types::PyBytes::new(py, &self.inner.to_bytes())
    }

    /// Read a share from bytes.
    ///
    /// Parameters
    /// ----------
    /// data : bytes
    ///     What `to_bytes` wrote.
    ///
    /// Returns
    /// -------
    /// PartialGram
    ///     The share.
    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<Self> {
        summed::PartialGram::from_bytes(data).map(|inner| PyPartialGram { inner }).map_err(py_err)
    }

    fn __repr__(&self) -> String {
        format!("lpvsid.PartialGram(records={}, columns={})", self.inner.records(), self.inner.columns())
    }
}

/// The projection of records summed: the singular values of Γ·K·Z0, and
/// the states of any record from it.
///
/// The realisation takes two more passes over the records: `output_part`
/// of each record, merged, gives `output_equation`; `state_part` of each
/// record with it, merged, gives `model`.
#[pyclass(name = "SummedProjection", module = "lpvsid")]
#[derive(Clone)]
struct PySummedProjection {
    inner: summed::SummedProjection,
}

#[pymethods]
impl PySummedProjection {
    /// The singular values of Γ·K·Z0, largest first.
    #[getter]
    fn singular_values<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.singular_values().to_vec())
    }

    /// The order the parameters ask for: the given one, or the largest gap.
    #[getter]
    fn order(&self) -> usize {
        self.inner.order()
    }

    /// The number of records summed.
    #[getter]
    fn records(&self) -> usize {
        self.inner.records()
    }

    /// A record's share of the output equation.
    ///
    /// Parameters
    /// ----------
    /// u : numpy.ndarray
    ///     The record's inputs, samples × r (float64).
    /// y : numpy.ndarray
    ///     Its outputs, samples × l (float64).
    /// mu : numpy.ndarray, optional
    ///     Its scheduling, samples × m (float64).
    /// n : int
    ///     The order.
    ///
    /// Returns
    /// -------
    /// PartialLeastSquares
    ///     The QR factor of the record's output-equation regressor and targets.
    #[pyo3(signature = (u, y, mu, n))]
    fn output_part(
        &self,
        py: Python<'_>,
        u: Option<PyReadonlyArray2<'_, f64>>,
        y: PyReadonlyArray2<'_, f64>,
        mu: Option<PyReadonlyArray2<'_, f64>>,
        n: usize,
    ) -> PyResult<PyPartialLeastSquares> {
        let data = dataset(u, &y, mu)?;
        let inner = &self.inner;
        py.detach(|| inner.output_part(&data, n)).map(|inner| PyPartialLeastSquares { inner }).map_err(py_err)
    }

    /// Solve the output equation from the merged shares.
    ///
    /// Parameters
    /// ----------
    /// n : int
    ///     The order.
    /// sums : PartialLeastSquares
    ///     Every record's `output_part`, merged.
    ///
    /// Returns
    /// -------
    /// OutputEquation
    ///     C, D and whether the innovations are zero.
    fn output_equation(&self, n: usize, sums: &PyPartialLeastSquares) -> PyResult<PyOutputEquation> {
        self.inner.output_equation(n, &sums.inner).map(|inner| PyOutputEquation { inner }).map_err(py_err)
    }

    /// A record's share of the state equation.
    ///
    /// Parameters
    /// ----------
    /// u : numpy.ndarray
    ///     The record's inputs, samples × r (float64).
    /// y : numpy.ndarray
    ///     Its outputs, samples × l (float64).
    /// mu : numpy.ndarray, optional
    ///     Its scheduling, samples × m (float64).
    /// n : int
    ///     The order.
    /// output : OutputEquation
    ///     The solved output equation (for the innovations).
    ///
    /// Returns
    /// -------
    /// PartialLeastSquares
    ///     The QR factor of the record's state-equation regressor and targets.
    #[pyo3(signature = (u, y, mu, n, output))]
    fn state_part(
        &self,
        py: Python<'_>,
        u: Option<PyReadonlyArray2<'_, f64>>,
        y: PyReadonlyArray2<'_, f64>,
        mu: Option<PyReadonlyArray2<'_, f64>>,
        n: usize,
        output: &PyOutputEquation,
    ) -> PyResult<PyPartialLeastSquares> {
        let data = dataset(u, &y, mu)?;
        let inner = &self.inner;
        py.detach(|| inner.state_part(&data, n, &output.inner)).map(|inner| PyPartialLeastSquares { inner }).map_err(py_err)
    }

    /// The model from the output equation and the merged state-equation shares.
    ///
    /// Parameters
    /// ----------
    /// n : int
    ///     The order.
    /// output : OutputEquation
    ///     The solved output equation.
    /// sums : PartialLeastSquares
    ///     Every record's `state_part`, merged.
    ///
    /// Returns
    /// -------
    /// Model
    ///     The identified model, its route "primal, summed over K records".
    fn model(&self, n: usize, output: &PyOutputEquation, sums: &PyPartialLeastSquares) -> PyResult<PyModel> {
        self.inner.model(n, &output.inner, &sums.inner).map(|inner| PyModel { inner }).map_err(py_err)
    }

    /// Write the projection as bytes.
    ///
    /// Returns
    /// -------
    /// bytes
    ///     A versioned binary form that `from_bytes` reads back.
    fn to_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, pyo3::types::PyBytes> {
        pyo3::types::PyBytes::new(py, &self.inner.to_bytes())
    }

    /// Read a projection from bytes.
    ///
    /// Parameters
    /// ----------
    /// data : bytes
    ///     What `to_bytes` wrote.
    ///
    /// Returns
    /// -------
    /// SummedProjection
    ///     The projection.
    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<Self> {
        summed::SummedProjection::from_bytes(data).map(|inner| PySummedProjection { inner }).map_err(py_err)
    }
}

/// One record's (or merged records') share of a realisation least squares.
#[pyclass(name = "PartialLeastSquares", module = "lpvsid")]
#[derive(Clone)]
struct PyPartialLeastSquares {
    inner: summed::PartialLeastSquares,
}

#[pymethods]
impl PyPartialLeastSquares {
    /// Merge another share of the same least squares into a new one.
    ///
    /// Parameters
    /// ----------
    /// other : PartialLeastSquares
    ///     A share of the same equation at the same order.
    ///
    /// Returns
    /// -------
    /// PartialLeastSquares
    ///     The factor of the two factors stacked.
    fn merge(&self, other: &PyPartialLeastSquares) -> PyResult<PyPartialLeastSquares> {
        let mut inner = self.inner.clone();
        inner.merge(&other.inner).map_err(py_err)?;
        Ok(PyPartialLeastSquares { inner })
    }

    /// The number of records merged into this share.
    #[getter]
    fn records(&self) -> usize {
        self.inner.records()
    }

    /// Write the share as bytes.
    ///
    /// Returns
    /// -------
    /// bytes
    ///     A versioned binary form that `from_bytes` reads back.
    fn to_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, pyo3::types::PyBytes> {
        pyo3::types::PyBytes::new(py, &self.inner.to_bytes())
    }

    /// Read a share from bytes.
    ///
    /// Parameters
    /// ----------
    /// data : bytes
    ///     What `to_bytes` wrote.
    ///
    /// Returns
    /// -------
    /// PartialLeastSquares
    ///     The share.
    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<Self> {
        summed::PartialLeastSquares::from_bytes(data).map(|inner| PyPartialLeastSquares { inner }).map_err(py_err)
    }
}

/// The output equation of a summed identification, solved.
#[pyclass(name = "OutputEquation", module = "lpvsid")]
#[derive(Clone)]
struct PyOutputEquation {
    inner: summed::OutputEquation,
}

#[pymethods]
impl PyOutputEquation {
    /// Write the output equation as bytes.
    ///
    /// Returns
    /// -------
    /// bytes
    ///     A versioned binary form that `from_bytes` reads back.
    fn to_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, pyo3::types::PyBytes> {
        pyo3::types::PyBytes::new(py, &self.inner.to_bytes())
    }

    /// Read an output equation from bytes.
    ///
    /// Parameters
    /// ----------
    /// data : bytes
    ///     What `to_bytes` wrote.
    ///
    /// Returns
    /// -------
    /// OutputEquation
    ///     The output equation.
    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<Self> {
        summed::OutputEquation::from_bytes(data).map(|inner| PyOutputEquation { inner }).map_err(py_err)
    }
}

/// One record's share of a summed identification.
#[pyfunction]
#[pyo3(signature = (u, y, mu, method, past, future, order, settings))]
#[allow(clippy::too_many_arguments)]
fn partial_gram(
    py: Python<'_>,
    u: Option<PyReadonlyArray2<'_, f64>>,
    y: PyReadonlyArray2<'_, f64>,
    mu: Option<PyReadonlyArray2<'_, f64>>,
    method: &str,
    past: usize,
    future: usize,
    order: Option<usize>,
    settings: Vec<(String, String)>,
) -> PyResult<PyPartialGram> {
    let p = params(method, past, future, order, settings)?;
    let data = dataset(u, &y, mu)?;
    py.detach(|| summed::PartialGram::of(&data, &p)).map(|inner| PyPartialGram { inner }).map_err(py_err)
}

#[pymodule]
fn _lpvsid(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", lpvsid::VERSION)?;
    m.add_class::<PyModel>()?;
    m.add_class::<PyProjection>()?;
    m.add_class::<PyPartialGram>()?;
    m.add_class::<PySummedProjection>()?;
    m.add_class::<PyPartialLeastSquares>()?;
    m.add_class::<PyOutputEquation>()?;
    m.add_function(wrap_pyfunction!(partial_gram, m)?)?;
    m.add_function(wrap_pyfunction!(identify, m)?)?;
    m.add_function(wrap_pyfunction!(choose_past, m)?)?;
    m.add_function(wrap_pyfunction!(fit, m)?)?;
    m.add_function(wrap_pyfunction!(identify_timed, m)?)?;
    m.add_function(wrap_pyfunction!(vaf, m)?)?;
    m.add_function(wrap_pyfunction!(montecarlo_lines, m)?)?;
    m.add_function(wrap_pyfunction!(generate, m)?)?;
    m.add_function(wrap_pyfunction!(case_truth, m)?)?;
    m.add_function(wrap_pyfunction!(case_names, m)?)?;
    m.add_function(wrap_pyfunction!(case_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(parameters, m)?)?;
    m.add_function(wrap_pyfunction!(read_data, m)?)?;
    Ok(())
}
