//! The crate's one error type. Every failure names the field, row, column or
//! option it comes from, so a user can fix the input without reading code.

use thiserror::Error;

/// Convenient alias used throughout the crate.
pub type Result<T> = std::result::Result<T, Error>;

/// Everything that can go wrong, from reading a CSV file to a failed
/// decomposition. Variants are specific on purpose: tests match on them.
#[derive(Debug, Error)]
pub enum Error {
    /// A file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The operating-system error.
        source: std::io::Error,
    },
    /// The CSV reader itself failed (bad quoting, invalid UTF-8, ...).
    #[error("{source_name}: malformed CSV{}: {}", line.map(|l| format!(" at line {l}")).unwrap_or_default(), one_line(message))]
    Csv {
        /// File name (or "<input>").
        source_name: String,
        /// 1-based line number where known.
        line: Option<u64>,
        /// What the CSV parser reported.
        message: String,
    },
    /// The file is not delimited text (a NumPy, MATLAB or HDF5 file, or
    /// other binary data).
    #[error("{source_name}: this is {format}, not CSV text; lpvsid reads comma-, semicolon- or tab-separated text with a header row (u1…, y1…, mu1…): {hint}")]
    NotCsv {
        /// File name (or "<input>").
        source_name: String,
        /// What the file looks like.
        format: String,
        /// How to get CSV from it.
        hint: String,
    },
    /// A NumPy or MATLAB data file that cannot be used: not readable, a
    /// missing array, an array of the wrong kind or shape.
    #[error("{source_name}: {}", one_line(message))]
    DataFile {
        /// File name.
        source_name: String,
        /// What is wrong and what would work.
        message: String,
    },
    /// The CSV file has no header row or no data rows.
    #[error("{source_name}: {}", one_line(message))]
    EmptyData {
        /// File name (or "<input>").
        source_name: String,
        /// What is missing.
        message: String,
    },
    /// A data row has a different number of fields than the header.
    #[error("{source_name}: line {line} has {found} fields, the header has {expected}")]
    RaggedRow {
        /// File name.
        source_name: String,
        /// 1-based line number in the file.
        line: u64,
        /// Number of header fields.
        expected: usize,
        /// Number of fields on this line.
        found: usize,
    },
    /// A field could not be parsed as a number.
    #[error("{source_name}: line {line}, column '{}': '{}' is not a number", one_line(column), one_line(value))]
    NotANumber {
        /// File name.
        source_name: String,
        /// 1-based line number in the file.
        line: u64,
        /// Column name from the header.
        column: String,
        /// The text found.
        value: String,
    },
    /// Values so large that the Gram products of the identification would
    /// overflow f64.
    #[error("the data reach {max:.3e}: their Gram products would overflow f64; scale the channels to unit variance (`scale`) or rescale the data")]
    DataTooLarge {
        /// The largest magnitude in the data.
        max: f64,
    },
    /// A value is NaN or infinite.
    #[error("{}{}, sample {sample}{}: value {value} is not finite", source_name.as_ref().map(|s| format!("{s}: ")).unwrap_or_default(), one_line(field), line.map(|l| format!(" (line {l})")).unwrap_or_default())]
    NonFinite {
        /// The file, when read from one.
        source_name: Option<String>,
        /// Channel name, e.g. `y2` or `inputs row 0`.
        field: String,
        /// 0-based sample index.
        sample: usize,
        /// 1-based line number in the file, when read from a file.
        line: Option<u64>,
        /// The offending value.
        value: f64,
    },
    /// A column asked for (by a column selection or by the model) is not in the header.
    #[error("column '{}' (from {option}) is not in the header; the header has: {}", one_line(name), one_line(available))]
    MissingColumn {
        /// The column name asked for.
        name: String,
        /// Which selection asked for it, e.g. `` `inputs` ``.
        option: String,
        /// The header's column names, comma separated.
        available: String,
    },
    /// A column name occurs more than once (in the header or in an option).
    #[error("column '{}' occurs more than once in {place}", one_line(name))]
    DuplicateColumn {
        /// The column name.
        name: String,
        /// `the header` or the option, e.g. `--inputs`.
        place: String,
    },
    /// The data set has no output channel.
    #[error("no output channels: name them with `outputs` or call the columns y1, y2, ...")]
    NoOutputs,
    /// Two signals of one data set have different lengths, or a matrix has
    /// the wrong shape.
    #[error("{what}: expected {expected}, found {found}")]
    DimensionMismatch {
        /// What was being checked.
        what: String,
        /// The expected size.
        expected: String,
        /// The size found.
        found: String,
    },
    /// The time column is not uniformly spaced.
    #[error(
        "{source_name}: time column '{}' is not uniformly spaced at line {line} (step {step}, first step {first_step})",
        one_line(column)
    )]
    NonUniformTime {
        /// File name.
        source_name: String,
        /// Column name.
        column: String,
        /// 1-based line number.
        line: u64,
        /// The step found there.
        step: f64,
        /// The first step.
        first_step: f64,
    },
    /// Not enough samples for the requested past/future windows.
    #[error("too few samples: {samples} given, but past window {past} and future window {future} need at least {minimum} ({reason})")]
    TooFewSamples {
        /// Samples in the data set.
        samples: usize,
        /// Past window p.
        past: usize,
        /// Future window f.
        future: usize,
        /// The smallest number of samples that works.
        minimum: usize,
        /// Why that many are needed.
        reason: String,
    },
    /// One experiment of several is shorter than one window.
    #[error("experiment {experiment} is too short: {samples} samples, but past window {past} and future window {future} need at least {minimum} in every experiment (no window spans two experiments)")]
    ExperimentTooShort {
        /// The experiment's name (its file, or "experiment k").
        experiment: String,
        /// Its samples.
        samples: usize,
        /// Past window p.
        past: usize,
        /// Future window f.
        future: usize,
        /// The smallest number of samples that works: p + f.
        minimum: usize,
    },
    /// Experiments to be used together whose channels differ.
    #[error(
        "experiment {experiment} has {found} {what} where experiment {first} has {expected}: every experiment needs the same channels"
    )]
    ExperimentMismatch {
        /// The experiment that differs.
        experiment: String,
        /// What differs ("inputs", "outputs", "scheduling signals", "sample time").
        what: String,
        /// What it has.
        found: String,
        /// The first experiment.
        first: String,
        /// What the first has.
        expected: String,
    },
    /// Too few samples for the refinement's parameters.
    #[error("too few samples to refine: {samples} given, but {parameters} parameters need at least {minimum} (twice as many equations, samples × outputs, as parameters)")]
    TooShortToRefine {
        /// Samples in the data set.
        samples: usize,
        /// The refinement's parameters (less the state basis's directions).
        parameters: usize,
        /// The smallest number of samples that works.
        minimum: usize,
    },
    /// Affine scheduling (mu^(1) = 1) is required, but the first scheduling
    /// column is not constant one.
    #[error(
        "scheduling column 1 ('{}') must be constant 1 (affine scheduling, thesis eq. 4.1); sample {sample} is {value}",
        one_line(column)
    )]
    SchedulingNotAffine {
        /// Name of the first scheduling column.
        column: String,
        /// First sample where it differs from 1.
        sample: usize,
        /// The value found.
        value: f64,
    },
    /// The scheduling signals are linearly dependent over the samples used
    /// (thesis §4.2.2): the local models cannot be told apart.
    #[error("scheduling has rank {rank} < m = {m} over samples {first}..={last} (thesis §4.2.2): the local models cannot be separated; drop a dependent scheduling column")]
    SchedulingRankDeficient {
        /// Numerical rank found.
        rank: usize,
        /// Number of scheduling signals.
        m: usize,
        /// First sample of the range checked.
        first: usize,
        /// Last sample of the range checked.
        last: usize,
    },
    /// An unknown identification method name.
    #[error("unknown method '{}'; expected one of: {expected}", one_line(name))]
    UnknownMethod {
        /// The name given.
        name: String,
        /// The method names there are, comma separated.
        expected: String,
    },
    /// A parameter of the library (an option of a method, a column
    /// selection, a setting) has a value that cannot be used. `param` is
    /// its name as a field (`past`, `regularisation`); parameters named in
    /// the message are in backticks, which the command line turns into its
    /// flags.
    #[error("invalid `{param}`: {}", one_line(message))]
    InvalidParameter {
        /// The parameter, e.g. `past`.
        param: String,
        /// What is wrong and what would work.
        message: String,
    },
    /// An option of the command line has a value that cannot be used.
    #[error("invalid {option}: {}", one_line(message))]
    InvalidOption {
        /// The option, e.g. `--future`.
        option: String,
        /// What is wrong and what would work.
        message: String,
    },
    /// The requested model order is larger than the projection supports.
    #[error("order {order} is larger than f·l = {max} (future window {future} × {outputs} outputs): raise `future` or lower `order`")]
    OrderTooLarge {
        /// The order requested.
        order: usize,
        /// The largest order possible.
        max: usize,
        /// Future window f.
        future: usize,
        /// Number of outputs l.
        outputs: usize,
    },
    /// The problem would need more memory than allowed (estimated before
    /// any work is done).
    #[error("{what} needs about {} of memory, more than the limit of {}: {hint}", human_bytes(*bytes), human_bytes(*limit))]
    TooBig {
        /// What would be built.
        what: String,
        /// Estimated peak bytes.
        bytes: u64,
        /// The limit in force.
        limit: u64,
        /// What to do instead.
        hint: String,
    },
    /// A model structure that appendix C's table does not allow.
    #[error("structure {structure} is not one of appendix C's model structures ({allowed}): {why}")]
    UnsupportedStructure {
        /// The structure asked for.
        structure: String,
        /// The structures allowed.
        allowed: String,
        /// Why this one is not.
        why: String,
    },
    /// A model file does not follow the `lpvsid-model-1` schema.
    #[error("model: {}", one_line(.0))]
    ModelFormat(String),
    /// No GPU adapter could be used (none present, or it lacks a needed feature).
    #[error("no usable GPU: {0}")]
    GpuUnavailable(String),
    /// A GPU step failed (validation, out of memory, device lost, mapping).
    #[error("GPU failure in {0}")]
    Gpu(String),
    /// A study stopped at a failed run (fail-fast): the runs finished before
    /// it are kept in the partial results file, which a resumed study reads.
    #[error("run {run_id} failed: {source}; {}", match partial { Some(p) => format!("the {kept} runs finished before it are kept in {p} (resume the study to run the rest)"), None => "no run had finished, so no results file was written".into() })]
    StudyStopped {
        /// The run that failed.
        run_id: u64,
        /// Runs kept in the partial file.
        kept: usize,
        /// The partial results file, when it holds any run.
        partial: Option<String>,
        /// Why the run failed.
        source: Box<Error>,
    },
    /// Every run of a study failed (each is recorded as an error line).
    #[error("all {runs} runs failed (recorded as error lines in {path}); the first, run {first_run}: {first_error}")]
    AllRunsFailed {
        /// Runs in the study (or shard).
        runs: usize,
        /// The results file.
        path: String,
        /// The first failed run.
        first_run: u64,
        /// Its error.
        first_error: String,
    },
    /// An error about the data of a file, with the file's name.
    #[error("{source_name}: {source}")]
    InFile {
        /// The file.
        source_name: String,
        /// The error.
        source: Box<Error>,
    },
    /// A simulation's state stopped being finite.
    #[error("simulation diverged at sample {sample}: the model is unstable on these data")]
    SimulationDiverged {
        /// The first sample with a non-finite state.
        sample: usize,
    },
    /// A closed-loop simulation's outputs stopped being finite: the loop
    /// diverged, or I − D F is singular.
    #[error("closed-loop simulation: I − D F is singular or the loop diverged at sample {sample}")]
    LoopDiverged {
        /// The first sample with a non-finite output.
        sample: usize,
    },
    /// A validation whose score would not mean anything (an unstable or
    /// divergent simulation): the score is refused rather than reported.
    #[error("{0}")]
    NotScorable(String),
    /// A dense decomposition of faer did not converge or hit a singular
    /// matrix; faer's own report is the source.
    #[error("numerical failure in {what}")]
    Decomposition {
        /// The decomposition and what it was of.
        what: String,
        /// faer's error.
        source: FaerError,
    },
    /// A dense decomposition did not converge or hit a singular matrix.
    #[error("numerical failure in {0}")]
    Numerical(String),
}

/// Text from the user's files (a field, a column name) with its control
/// characters escaped, so that every message stays on one line (a quoted
/// CSV field may hold a line break).
fn one_line(s: &str) -> String {
    if !s.chars().any(char::is_control) {
        return s.to_string();
    }
    s.chars().map(|c| if c.is_control() { c.escape_default().to_string() } else { c.to_string() }).collect()
}

/// faer's report of a failed decomposition (its error value, as text: not
/// every faer error type implements `std::error::Error`).
#[derive(Debug)]
pub struct FaerError(pub String);

impl std::fmt::Display for FaerError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "faer: {}", self.0)
    }
}

impl std::error::Error for FaerError {}

impl Error {
    /// A failed faer decomposition of `what`, keeping faer's error.
    pub(crate) fn decomposition(what: impl Into<String>, e: impl std::fmt::Debug) -> Self {
        Error::Decomposition { what: what.into(), source: FaerError(format!("{e:?}")) }
    }

    /// This error with the file it is about named in front (`train.csv:
    /// too few samples …`), unless the message already starts with it or
    /// names its own experiment (of several, each its own file: a name in
    /// front would be one of several files, and maybe the wrong one).
    pub fn in_file(self, source_name: &str) -> Error {
        let names_itself = matches!(self, Error::ExperimentTooShort { .. } | Error::ExperimentMismatch { .. });
        if names_itself || self.to_string().starts_with(source_name) {
            self
        } else {
            Error::InFile { source_name: source_name.to_string(), source: Box::new(self) }
        }
    }

    /// Whether this error is about the data themselves (their size, values
    /// or scheduling) rather than an option, a model or the machine.
    pub fn is_data_error(&self) -> bool {
        matches!(
            self,
            Error::TooFewSamples { .. }
                | Error::ExperimentTooShort { .. }
                | Error::ExperimentMismatch { .. }
                | Error::TooShortToRefine { .. }
                | Error::SchedulingNotAffine { .. }
                | Error::SchedulingRankDeficient { .. }
                | Error::DataTooLarge { .. }
                | Error::NoOutputs
                | Error::NonFinite { .. }
                | Error::MissingColumn { .. }
                | Error::DuplicateColumn { .. }
        )
    }

    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Error::Io { path: path.display().to_string(), source }
    }

    pub(crate) fn param(param: &str, message: impl Into<String>) -> Self {
        Error::InvalidParameter { param: param.to_string(), message: message.into() }
    }

    pub(crate) fn dims(what: impl Into<String>, expected: impl ToString, found: impl ToString) -> Self {
        Error::DimensionMismatch { what: what.into(), expected: expected.to_string(), found: found.to_string() }
    }
}

/// Seconds for messages ("66 ms", "3.6 s", "12 min").
pub(crate) fn human_seconds(s: f64) -> String {
    if s < 1.0 {
        format!("{:.0} ms", (s * 1e3).max(1.0))
    } else if s < 600.0 {
        format!("{s:.1} s")
    } else {
        format!("{:.0} min", s / 60.0)
    }
}

/// Bytes in binary units for messages ("1.5 GiB").
pub(crate) fn human_bytes(b: u64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut v = b as f64;
    let mut i = 0;
    while v >= 1024.0 && i + 1 < units.len() {
        v /= 1024.0;
        i += 1;
    }
    if i == 0 {
        format!("{b} B")
    } else {
        format!("{v:.1} {}", units[i])
    }
}
