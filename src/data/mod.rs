//! Measured data: the [`Dataset`] (inputs u: r×N, outputs y: l×N, scheduling
//! mu: m×N, rows are channels and columns are samples, everywhere in the
//! crate), its CSV reader and writer, and all validation of raw input.
//! Nothing downstream re-checks raw values: a `Dataset` that exists is finite
//! and consistently shaped.

#[cfg(feature = "formats")]
mod arrays;
mod csv_io;
#[cfg(feature = "formats")]
pub mod mat;
#[cfg(feature = "formats")]
pub mod npy;

#[cfg(feature = "formats")]
pub use arrays::ArraysLoad;
#[cfg(feature = "nalgebra")]
mod interop;
pub use csv_io::{CsvColumns, CsvLoad};
#[cfg(feature = "nalgebra")]
pub use interop::{from_nalgebra, to_nalgebra};

use crate::error::{Error, Result};
use faer::{Mat, MatRef};

/// Input, output and scheduling samples of one experiment, or of several
/// joined end to end ([`Dataset::join`]).
///
/// Layout: one row per channel, one column per sample (u is r×N, y is l×N,
/// mu is m×N). `m = 0` means no scheduling was given (LTI data). The
/// samples of several experiments lie one record after the other; the
/// data set keeps where each begins ([`Dataset::experiments`]), and every
/// method builds its windows inside one experiment, never across a joint.
#[derive(Clone, Debug)]
pub struct Dataset {
    u: Packed,
    y: Packed,
    mu: Packed,
    input_names: Vec<String>,
    output_names: Vec<String>,
    scheduling_names: Vec<String>,
    sample_time: Option<f64>,
    experiments: Vec<Experiment>,
}

/// One experiment (record) of a data set: its samples in the joined record
/// and its name.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Experiment {
    /// The file it came from or the name it was given; `None` for an
    /// unnamed record (messages then number it).
    pub name: Option<String>,
    /// Its samples in the data set.
    pub samples: std::ops::Range<usize>,
}

impl Experiment {
    /// The experiment as messages name it: its name in backticks, or its
    /// 1-based number `index + 1`.
    pub fn label(&self, index: usize) -> String {
        match &self.name {
            Some(n) => format!("`{n}`"),
            None => format!("{}", index + 1),
        }
    }

    /// The experiment as a table heads it: its name, or `experiment k`
    /// (1-based) where it has none.
    pub fn heading(&self, index: usize) -> String {
        self.name.clone().unwrap_or_else(|| format!("experiment {}", index + 1))
    }
}

fn one_experiment(n: usize) -> Vec<Experiment> {
    vec![Experiment { name: None, samples: 0..n }]
}

/// A channels × samples matrix stored densely, column after column with no
/// padding. faer's `Mat` pads every column to 8 f64 (64 bytes), so a 3 × N
/// signal took 8·N values: at N = 10⁶ the data's 9 channels held 192 MB
/// instead of 72 MB (measured).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Packed {
    values: Vec<f64>,
    rows: usize,
    cols: usize,
}

impl Packed {
    pub(crate) fn from_mat(m: MatRef<'_, f64>) -> Self {
        let (rows, cols) = m.shape();
        let mut values = Vec::with_capacity(rows * cols);
        for k in 0..cols {
            for i in 0..rows {
                values.push(m[(i, k)]);
            }
        }
        Packed { values, rows, cols }
    }

    /// From `values`, column after column (`rows` × `cols`).
    pub(crate) fn from_values(values: Vec<f64>, rows: usize, cols: usize) -> Self {
        assert_eq!(values.len(), rows * cols, "a packed matrix holds rows × cols values");
        Packed { values, rows, cols }
    }

    /// Column `k`'s values.
    pub(crate) fn column(&self, k: usize) -> &[f64] {
        &self.values[k * self.rows..(k + 1) * self.rows]
    }

    /// From one vector per channel (each `cols` long).
    pub(crate) fn from_channels(channels: &[Vec<f64>], cols: usize) -> Self {
        let rows = channels.len();
        let mut values = Vec::with_capacity(rows * cols);
        for k in 0..cols {
            for c in channels {
                values.push(c[k]);
            }
        }
        Packed { values, rows, cols }
    }

    fn empty(cols: usize) -> Self {
        Packed { values: Vec::new(), rows: 0, cols }
    }

    /// Samples `range` (columns).
    fn columns(&self, range: std::ops::Range<usize>) -> Self {
        let values = self.values[range.start * self.rows..range.end * self.rows].to_vec();
        Packed { values, rows: self.rows, cols: range.len() }
    }

    pub(crate) fn as_ref(&self) -> MatRef<'_, f64> {
        MatRef::from_column_major_slice(&self.values, self.rows, self.cols)
    }

    fn nrows(&self) -> usize {
        self.rows
    }

    fn ncols(&self) -> usize {
        self.cols
    }
}

fn default_names(prefix: &str, count: usize) -> Vec<String> {
    (1..=count).map(|k| format!("{prefix}{k}")).collect()
}

fn check_finite(m: MatRef<'_, f64>, names: &[String]) -> Result<()> {
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            let v = m[(i, j)];
            if !v.is_finite() {
                return Err(Error::NonFinite { source_name: None, field: names[i].clone(), sample: j, line: None, value: v });
            }
        }
    }
    Ok(())
}

impl Dataset {
    /// A data set from matrices (rows = channels, columns = samples).
    /// `mu = None` means no scheduling. Checks that every signal has the same
    /// number of samples (the outputs' column count, also when there are no
    /// outputs, as for data that are only simulated), that there is at least
    /// one sample, and that every value is finite. The matrices are taken as given
    /// (never rescaled or reordered).
    pub fn new(u: Mat<f64>, y: Mat<f64>, mu: Option<Mat<f64>>) -> Result<Self> {
        let n = y.ncols();
        let mu = mu.unwrap_or_else(|| Mat::zeros(0, n));
        if n == 0 {
            return Err(Error::dims("outputs", "at least one sample", "0 samples"));
        }
        if u.ncols() != n && (u.nrows() != 0) {
            return Err(Error::dims("inputs", format!("{n} samples (as the outputs)"), format!("{} samples", u.ncols())));
        }
        if mu.ncols() != n && mu.nrows() != 0 {
            return Err(Error::dims("scheduling", format!("{n} samples (as the outputs)"), format!("{} samples", mu.ncols())));
        }
        let pack = |m: Mat<f64>| if m.nrows() == 0 { Packed::empty(n) } else { Packed::from_mat(m.as_ref()) };
        Dataset::from_packed(pack(u), pack(y), pack(mu))
    }

    /// [`Dataset::new`] from packed signals (the CSV reader's path, which
    /// never holds a padded copy).
    pub(crate) fn from_packed(u: Packed, y: Packed, mu: Packed) -> Result<Self> {
        let n = y.ncols();
        if n == 0 {
            return Err(Error::dims("outputs", "at least one sample", "0 samples"));
        }
        for (what, p) in [("inputs", &u), ("scheduling", &mu)] {
            if p.ncols() != n && p.nrows() != 0 {
                return Err(Error::dims(what, format!("{n} samples (as the outputs)"), format!("{} samples", p.ncols())));
            }
        }
        let u = if u.nrows() == 0 { Packed::empty(n) } else { u };
        let mu = if mu.nrows() == 0 { Packed::empty(n) } else { mu };
        let input_names = default_names("u", u.nrows());
        let output_names = default_names("y", y.nrows());
        let scheduling_names = default_names("mu", mu.nrows());
        check_finite(u.as_ref(), &input_names)?;
        check_finite(y.as_ref(), &output_names)?;
        check_finite(mu.as_ref(), &scheduling_names)?;
        Ok(Dataset { u, y, mu, input_names, output_names, scheduling_names, sample_time: None, experiments: one_experiment(n) })
    }

    /// A data set from arrays of rows (one `Vec` per channel), as
    /// [`Dataset::new`]. Pass an empty slice for no inputs or no scheduling.
    pub fn from_rows(u: &[Vec<f64>], y: &[Vec<f64>], mu: &[Vec<f64>]) -> Result<Self> {
        if y.is_empty() {
            return Err(Error::NoOutputs);
        }
        let n = y[0].len();
        let to_mat = |rows: &[Vec<f64>], what: &str| -> Result<Mat<f64>> {
            for (i, r) in rows.iter().enumerate() {
                if r.len() != n {
                    return Err(Error::dims(format!("{what} row {i}"), format!("{n} samples (as y1)"), format!("{} samples", r.len())));
                }
            }
            Ok(Mat::from_fn(rows.len(), n, |i, j| rows[i][j]))
        };
        let u = to_mat(u, "inputs")?;
        let y = to_mat(y, "outputs")?;
        let mu = to_mat(mu, "scheduling")?;
        Dataset::new(u, y, if mu.nrows() == 0 { None } else { Some(mu) })
    }

    /// Sets the sample time in seconds (must be positive and finite).
    pub fn with_sample_time(mut self, dt: f64) -> Result<Self> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::param("sample time", format!("must be a positive number of seconds, got {dt}")));
        }
        self.sample_time = Some(dt);
        Ok(self)
    }

    /// Renames the channels (used by the CSV reader; names appear in errors
    /// and in written CSV files).
    pub fn with_names(mut self, inputs: Vec<String>, outputs: Vec<String>, scheduling: Vec<String>) -> Result<Self> {
        for (names, count, what) in [
            (&inputs, self.u.nrows(), "input names"),
            (&outputs, self.y.nrows(), "output names"),
            (&scheduling, self.mu.nrows(), "scheduling names"),
        ] {
            if names.len() != count {
                return Err(Error::dims(what, count, names.len()));
            }
        }
        self.input_names = inputs;
        self.output_names = outputs;
        self.scheduling_names = scheduling;
        Ok(self)
    }

    /// Replaces the scheduling (e.g. the bilinear scheduling [1; u] built
    /// from the inputs). Validated as in [`Dataset::new`].
    pub fn with_scheduling(&self, mu: Mat<f64>) -> Result<Self> {
        let mut d = Dataset::new(self.u.as_ref().to_owned(), self.y.as_ref().to_owned(), Some(mu))?;
        d.input_names = self.input_names.clone();
        d.output_names = self.output_names.clone();
        d.sample_time = self.sample_time;
        d.experiments = self.experiments.clone();
        Ok(d)
    }

    /// The same data without scheduling (what LTI methods use).
    pub fn without_scheduling(&self) -> Self {
        let mut d = self.clone();
        d.mu = Packed::empty(self.samples());
        d.scheduling_names.clear();
        d
    }

    /// Samples `range` of every signal, with the same names and sample
    /// time (a record cut from a longer one). An empty range, or one past
    /// the last sample, is an error naming it.
    pub fn samples_range(&self, range: std::ops::Range<usize>) -> Result<Self> {
        if range.start >= range.end || range.end > self.samples() {
            return Err(Error::dims(
                "samples range",
                format!("a non-empty range within 0..{}", self.samples()),
                format!("{}..{}", range.start, range.end),
            ));
        }
        let experiments = self
            .experiments
            .iter()
            .filter(|e| e.samples.start < range.end && e.samples.end > range.start)
            .map(|e| Experiment {
                name: e.name.clone(),
                samples: e.samples.start.max(range.start) - range.start..e.samples.end.min(range.end) - range.start,
            })
            .collect();
        let cut = Dataset {
            u: self.u.columns(range.clone()),
            y: self.y.columns(range.clone()),
            mu: self.mu.columns(range),
            ..self.clone_names()
        };
        Ok(Dataset { experiments, ..cut })
    }

    /// Several experiments as one data set: their samples one record
    /// after the other, with the joints kept, so that no window of any
    /// method spans two experiments (each experiment's windows are its
    /// own; the regressions use the union of them). Every experiment must
    /// have the same inputs, outputs and scheduling signals, in number,
    /// and the same sample time where both give one: otherwise an error
    /// names the experiment. The first experiment's channel names are
    /// kept; each part's own experiments (and names) are kept in order.
    pub fn join(parts: &[Dataset]) -> Result<Dataset> {
        let first = parts.first().ok_or_else(|| Error::dims("experiments", "at least one", 0))?;
        let label = |k: usize, d: &Dataset| match &d.experiments[0].name {
            Some(n) if d.experiments.len() == 1 => format!("`{n}`"),
            _ => format!("{}", k + 1),
        };
        for (k, d) in parts.iter().enumerate().skip(1) {
            for (what, found, expected) in [
                ("inputs", d.inputs(), first.inputs()),
                ("outputs", d.outputs(), first.outputs()),
                ("scheduling signals", d.scheduling(), first.scheduling()),
            ] {
                if found != expected {
                    return Err(Error::ExperimentMismatch {
                        experiment: label(k, d),
                        what: what.into(),
                        found: found.to_string(),
                        first: label(0, first),
                        expected: expected.to_string(),
                    });
                }
            }
            if let (Some(a), Some(b)) = (first.sample_time, d.sample_time) {
                if (a - b).abs() > 1e-9 * a.abs() {
                    return Err(Error::ExperimentMismatch {
                        experiment: label(k, d),
                        what: "sample time".into(),
                        found: format!("{b} s"),
                        first: label(0, first),
                        expected: format!("{a} s"),
                    });
                }
            }
        }
        let cat = |get: fn(&Dataset) -> &Packed| {
            let rows = get(first).rows;
            let values: Vec<f64> = parts.iter().flat_map(|d| get(d).values.iter().copied()).collect();
            let cols = parts.iter().map(|d| d.samples()).sum();
            Packed { values, rows, cols }
        };
        let mut experiments = Vec::new();
        let mut offset = 0;
        for d in parts {
            for e in &d.experiments {
                experiments.push(Experiment { name: e.name.clone(), samples: e.samples.start + offset..e.samples.end + offset });
            }
            offset += d.samples();
        }
        let sample_time = first.sample_time.or_else(|| parts.iter().find_map(|d| d.sample_time));
        Ok(Dataset { u: cat(|d| &d.u), y: cat(|d| &d.y), mu: cat(|d| &d.mu), sample_time, experiments, ..first.clone_names() })
    }

    /// Names the experiment of a one-experiment data set (the file it came
    /// from: messages about several experiments name it).
    pub fn with_name(mut self, name: impl Into<String>) -> Self {
        if self.experiments.len() == 1 {
            self.experiments[0].name = Some(name.into());
        }
        self
    }

    /// The experiments, in order (one for a single record).
    pub fn experiments(&self) -> &[Experiment] {
        &self.experiments
    }

    /// Experiment `index` alone, as its own data set.
    pub fn experiment(&self, index: usize) -> Result<Dataset> {
        let e = self.experiments.get(index).ok_or_else(|| Error::dims("experiment", format!("< {}", self.experiments.len()), index))?;
        let mut d = self.samples_range(e.samples.clone())?;
        d.experiments = vec![Experiment { name: e.name.clone(), samples: 0..e.samples.len() }];
        Ok(d)
    }

    /// The first sample of every experiment after the first: where a
    /// recursion over the samples (a simulation, a predictor) starts again.
    pub fn joints(&self) -> Vec<usize> {
        self.experiments.iter().skip(1).map(|e| e.samples.start).collect()
    }

    /// The regression columns of past window p and future window f, as
    /// ranges of window starts k (the window reads samples k..k + p + f):
    /// for each experiment, k from its first sample to its last − p − f + 1,
    /// so no window spans a joint. One range for a single record, 0..Ñ.
    pub fn window_columns(&self, past: usize, future: usize) -> Vec<std::ops::Range<usize>> {
        self.experiments
            .iter()
            .filter(|e| e.samples.len() + 1 > past + future)
            .map(|e| e.samples.start..e.samples.end + 1 - past - future)
            .collect()
    }

    /// The same data less an operating point: u − u₀ and y − y₀ per
    /// channel (the scheduling, names and sample time kept). `u0` and `y0`
    /// hold one value per input and per output.
    pub fn less_offsets(&self, u0: &[f64], y0: &[f64]) -> Result<Self> {
        if u0.len() != self.inputs() || y0.len() != self.outputs() {
            return Err(Error::dims(
                "offsets (inputs, outputs)",
                format!("{}, {}", self.inputs(), self.outputs()),
                format!("{}, {}", u0.len(), y0.len()),
            ));
        }
        let shift = |m: &Packed, by: &[f64]| {
            let values = m.values.iter().enumerate().map(|(i, v)| v - by[i % m.rows]).collect();
            Packed { values, rows: m.rows, cols: m.cols }
        };
        Ok(Dataset { u: shift(&self.u, u0), y: shift(&self.y, y0), mu: self.mu.clone(), ..self.clone_names() })
    }

    /// The names and sample time with empty signals (for building a
    /// derived data set field by field).
    fn clone_names(&self) -> Self {
        let cols = self.samples();
        Dataset {
            u: Packed::empty(cols),
            y: Packed::empty(cols),
            mu: Packed::empty(cols),
            input_names: self.input_names.clone(),
            output_names: self.output_names.clone(),
            scheduling_names: self.scheduling_names.clone(),
            sample_time: self.sample_time,
            experiments: self.experiments.clone(),
        }
    }

    /// Number of samples N.
    pub fn samples(&self) -> usize {
        self.y.ncols()
    }
    /// Number of inputs r.
    pub fn inputs(&self) -> usize {
        self.u.nrows()
    }
    /// Number of outputs l.
    pub fn outputs(&self) -> usize {
        self.y.nrows()
    }
    /// Number of scheduling signals m (0 when none was given).
    pub fn scheduling(&self) -> usize {
        self.mu.nrows()
    }
    /// Inputs u (r×N).
    pub fn u(&self) -> MatRef<'_, f64> {
        self.u.as_ref()
    }
    /// Outputs y (l×N).
    pub fn y(&self) -> MatRef<'_, f64> {
        self.y.as_ref()
    }
    /// Scheduling mu (m×N).
    pub fn mu(&self) -> MatRef<'_, f64> {
        self.mu.as_ref()
    }
    /// Sample time in seconds, if known.
    pub fn sample_time(&self) -> Option<f64> {
        self.sample_time
    }
    /// Input channel names.
    pub fn input_names(&self) -> &[String] {
        &self.input_names
    }
    /// Output channel names.
    pub fn output_names(&self) -> &[String] {
        &self.output_names
    }
    /// Scheduling channel names.
    pub fn scheduling_names(&self) -> &[String] {
        &self.scheduling_names
    }

    /// Checks that the data hold enough samples for past window `past`,
    /// future window `future` and at least `min_columns` regression columns
    /// (Ñ = N − p − f + 1 ≥ min_columns), and returns Ñ. `reason` explains
    /// in the error what the columns are needed for.
    pub fn check_windows(&self, past: usize, future: usize, min_columns: usize, reason: &str) -> Result<usize> {
        if past == 0 {
            return Err(Error::param("past", "the past window p must be at least 1"));
        }
        if future == 0 {
            return Err(Error::param("future", "the future window f must be at least 1"));
        }
        if self.experiments.len() > 1 {
            for (k, e) in self.experiments.iter().enumerate() {
                if e.samples.len() < past + future {
                    return Err(Error::ExperimentTooShort {
                        experiment: e.label(k),
                        samples: e.samples.len(),
                        past,
                        future,
                        minimum: past + future,
                    });
                }
            }
        }
        let columns: usize = self.window_columns(past, future).iter().map(|r| r.len()).sum();
        let n = self.samples();
        if columns < min_columns.max(1) {
            // Each experiment loses p + f − 1 samples to its windows.
            let minimum = self.experiments.len() * (past + future - 1) + min_columns.max(1);
            return Err(Error::TooFewSamples { samples: n, past, future, minimum, reason: reason.to_string() });
        }
        Ok(columns)
    }

    /// Checks affine scheduling: the first scheduling signal must be
    /// constant one (thesis eq. 4.1, mu^(1) = 1).
    pub fn check_affine(&self) -> Result<()> {
        if self.scheduling() == 0 {
            return Err(Error::param("scheduling", "LPV methods need scheduling columns (mu1 = 1, mu2, ...)"));
        }
        for k in 0..self.samples() {
            let v = self.mu.as_ref()[(0, k)];
            if (v - 1.0).abs() > 1e-12 {
                return Err(Error::SchedulingNotAffine { column: self.scheduling_names[0].clone(), sample: k, value: v });
            }
        }
        Ok(())
    }

    /// Checks that the scheduling signals are linearly independent over
    /// samples `first..=last` (thesis §4.2.2): otherwise the local models
    /// A_i, B_i, ... are not identifiable from these data.
    pub fn check_scheduling_rank(&self, first: usize, last: usize) -> Result<()> {
        let m = self.scheduling();
        if m == 0 || last < first || last >= self.samples() {
            return Err(Error::param("scheduling range", format!("samples {first}..={last} are not inside 0..{}", self.samples())));
        }
        let block = self.mu.as_ref().subcols(first, last - first + 1);
        let rank = crate::linalg::rank(block)?;
        if rank < m {
            return Err(Error::SchedulingRankDeficient { rank, m, first, last });
        }
        Ok(())
    }
}
