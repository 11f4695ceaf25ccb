//! CSV reading and writing for [`Dataset`]. A header row names the columns;
//! columns are chosen by name, by default every `u<k>`, `y<k>`, `mu<k>` in
//! numeric order. A column named `t` or `time` gives the sample time.

use super::Dataset;

/// What a file that is not delimited text looks like, from its first bytes,
/// with a hint on getting CSV out of it.
fn binary_format(head: &[u8]) -> Option<(&'static str, &'static str)> {
    const HDF5: &[u8] = b"\x89HDF\r\n\x1a\n";
    if head.starts_with(b"\x93NUMPY") {
        return Some((
            "a NumPy .npy file",
            "write it as CSV, e.g. numpy.savetxt(path, np.column_stack([u, y, mu]), delimiter=',', header='u1,y1,mu1', comments='')",
        ));
    }
    if head.starts_with(b"PK\x03\x04") {
        return Some(("a zip archive (a NumPy .npz file?)", "write its arrays as CSV, e.g. with numpy.savetxt"));
    }
    if head.starts_with(b"MATLAB 5.0 MAT-file") {
        return Some((
            "a MATLAB .mat (v5) file",
            "write it as CSV from MATLAB, e.g. writematrix([u y mu], 'data.csv') under a header line u1,…,y1,…,mu1,…",
        ));
    }
    if head.starts_with(HDF5) || (head.len() >= 520 && &head[512..520] == HDF5) {
        return Some((
            "an HDF5 file (a MATLAB v7.3 .mat file?)",
            "v7.3 .mat files are HDF5; write the data as CSV from MATLAB (writematrix)",
        ));
    }
    let sample = &head[..head.len().min(4096)];
    let text = match std::str::from_utf8(sample) {
        Ok(t) => t,
        // A multi-byte character cut at the end of the sample is still text.
        Err(e) if e.error_len().is_none() => std::str::from_utf8(&sample[..e.valid_up_to()]).unwrap_or(""),
        Err(_) => return Some(("binary data", "export the signals as text, one column per channel")),
    };
    if text.chars().any(|c| c == '\0' || (c.is_control() && !c.is_whitespace())) {
        return Some(("binary data", "export the signals as text, one column per channel"));
    }
    None
}
use crate::error::{Error, Result};
use faer::Mat;
use std::collections::HashMap;
use std::io::{Read, Write};
use std::path::Path;

/// Which CSV columns become inputs, outputs and scheduling. `None` selects
/// every column named `u<k>` (resp. `y<k>`, `mu<k>`) in numeric order of k;
/// `Some(vec![])` selects none.
#[derive(Clone, Debug, Default)]
pub struct CsvColumns {
    /// Input columns (`--inputs`).
    pub inputs: Option<Vec<String>>,
    /// Output columns (`--outputs`).
    pub outputs: Option<Vec<String>>,
    /// Scheduling columns (`--scheduling`).
    pub scheduling: Option<Vec<String>>,
    /// Accept a file without output columns (for simulation); otherwise
    /// no outputs is an error.
    pub outputs_optional: bool,
}

/// A data set read from CSV, with what the reader decided.
#[derive(Debug)]
pub struct CsvLoad {
    /// The data.
    pub data: Dataset,
    /// Header columns that were not used (the CLI prints a note).
    pub ignored: Vec<String>,
    /// The time column the sample time was taken from, if any.
    pub time_column: Option<String>,
}

/// Columns named `prefix<k>` (k a positive integer), sorted by k.
fn pattern_columns(header: &[String], prefix: &str) -> Vec<String> {
    let mut found: Vec<(u64, String)> = header
        .iter()
        .filter_map(|h| {
            let rest = h.strip_prefix(prefix)?;
            if rest.is_empty() || !rest.bytes().all(|b| b.is_ascii_digit()) {
                return None;
            }
            Some((rest.parse().ok()?, h.clone()))
        })
        .collect();
    found.sort();
    found.into_iter().map(|(_, h)| h).collect()
}

fn select(header: &[String], index: &HashMap<&str, usize>, chosen: &Option<Vec<String>>, prefix: &str, option: &str) -> Result<Vec<usize>> {
    let names = match chosen {
        Some(list) => list.clone(),
        None => pattern_columns(header, prefix),
    };
    let mut out = Vec::with_capacity(names.len());
    for (i, name) in names.iter().enumerate() {
        if names[..i].contains(name) {
            return Err(Error::DuplicateColumn { name: name.clone(), place: option.to_string() });
        }
        match index.get(name.as_str()) {
            Some(&c) => out.push(c),
            None => return Err(Error::MissingColumn { name: name.clone(), option: option.to_string(), available: header.join(", ") }),
        }
    }
    Ok(out)
}

impl Dataset {
    /// Reads any data file the command line accepts. Built without the
    /// `formats` feature: CSV alone (a NumPy or MATLAB file is refused as
    /// what it is). The note says how named arrays were read (never here).
    #[cfg(not(feature = "formats"))]
    pub fn read_file(path: &Path, columns: &CsvColumns) -> Result<(CsvLoad, Option<String>)> {
        Ok((Dataset::read_csv(path, columns)?, None))
    }

    /// Reads a data set from a CSV file (see [`Dataset::parse_csv`]).
    pub fn read_csv(path: &Path, columns: &CsvColumns) -> Result<CsvLoad> {
        let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        Dataset::parse_csv(std::io::BufReader::new(file), &path.display().to_string(), columns)
    }

    /// Reads a data set from CSV text: one header row, then one row per
    /// sample. Every error names `source_name`, the line and the column.
    ///
    /// The delimiter is the header's: a comma, or else a semicolon or a tab
    /// when the header has one and no comma. Files that start like a NumPy
    /// (.npy, .npz), MATLAB (.mat v5, v7.3/HDF5) or other binary file are
    /// refused as such, before any parsing.
    pub fn parse_csv<R: Read>(reader: R, source_name: &str, columns: &CsvColumns) -> Result<CsvLoad> {
        let mut reader = std::io::BufReader::new(reader);
        let head = std::io::BufRead::fill_buf(&mut reader).map_err(|e| Error::Io { path: source_name.to_string(), source: e })?.to_vec();
        if let Some((format, hint)) = binary_format(&head) {
            return Err(Error::NotCsv { source_name: source_name.into(), format: format.into(), hint: hint.into() });
        }
        let delimiter = delimiter_of(&head);
        let mut rdr =
            csv::ReaderBuilder::new().has_headers(true).flexible(true).trim(csv::Trim::All).delimiter(delimiter).from_reader(reader);
        let csv_err = |e: csv::Error| Error::Csv {
            source_name: source_name.to_string(),
            line: e.position().map(|p| p.line()),
            message: e.to_string(),
        };
        let header: Vec<String> = rdr.headers().map_err(csv_err)?.iter().map(|s| s.to_string()).collect();
        if header.is_empty() || header.iter().all(|h| h.is_empty()) {
            return Err(Error::EmptyData { source_name: source_name.into(), message: "no header row".into() });
        }
        let mut index = HashMap::new();
        for (c, h) in header.iter().enumerate() {
            if index.insert(h.as_str(), c).is_some() {
                return Err(Error::DuplicateColumn { name: h.clone(), place: "the header".into() });
            }
        }
        let ui = select(&header, &index, &columns.inputs, "u", "`inputs`")?;
        let yi = select(&header, &index, &columns.outputs, "y", "`outputs`")?;
        let mi = select(&header, &index, &columns.scheduling, "mu", "`scheduling`")?;
        if yi.is_empty() && !columns.outputs_optional {
            return Err(Error::NoOutputs);
        }
        for (a, la, b, lb) in
            [(&ui, "`inputs`", &yi, "`outputs`"), (&ui, "`inputs`", &mi, "`scheduling`"), (&yi, "`outputs`", &mi, "`scheduling`")]
        {
            if let Some(c) = a.iter().find(|c| b.contains(c)) {
                return Err(Error::DuplicateColumn { name: header[*c].clone(), place: format!("{la} and {lb}") });
            }
        }
        let time_col = header
            .iter()
            .position(|h| h.eq_ignore_ascii_case("t") || h.eq_ignore_ascii_case("time"))
            .filter(|c| !ui.contains(c) && !yi.contains(c) && !mi.contains(c));
        let used: Vec<usize> = ui.iter().chain(&yi).chain(&mi).copied().chain(time_col).collect();
        let ignored: Vec<String> = (0..header.len()).filter(|c| !used.contains(c)).map(|c| header[c].clone()).collect();

        let (mut u, mut y, mut mu, mut t) =
            (vec![Vec::new(); ui.len()], vec![Vec::new(); yi.len()], vec![Vec::new(); mi.len()], Vec::new());
        let mut lines = Vec::new();
        let mut record = csv::StringRecord::new();
        while rdr.read_record(&mut record).map_err(csv_err)? {
            let line = record.position().map_or(0, |p| p.line());
            if record.len() == 1 && record[0].is_empty() {
                continue; // blank line
            }
            if record.len() != header.len() {
                return Err(Error::RaggedRow { source_name: source_name.into(), line, expected: header.len(), found: record.len() });
            }
            let sample = lines.len();
            let parse = |c: usize| -> Result<f64> {
                let text = &record[c];
                let v: f64 = text.parse().map_err(|_| Error::NotANumber {
                    source_name: source_name.into(),
                    line,
                    column: header[c].clone(),
                    value: text.to_string(),
                })?;
                if !v.is_finite() {
                    return Err(Error::NonFinite {
                        source_name: Some(source_name.into()),
                        field: header[c].clone(),
                        sample,
                        line: Some(line),
                        value: v,
                    });
                }
                Ok(v)
            };
            for (dst, cols) in [(&mut u, &ui), (&mut y, &yi), (&mut mu, &mi)] {
                for (row, &c) in dst.iter_mut().zip(cols.iter()) {
                    row.push(parse(c)?);
                }
            }
            if let Some(c) = time_col {
                t.push(parse(c)?);
            }
            lines.push(line);
        }
        if lines.is_empty() {
            return Err(Error::EmptyData { source_name: source_name.into(), message: "the header is followed by no data rows".into() });
        }
        let names = |cols: &[usize]| cols.iter().map(|&c| header[c].clone()).collect::<Vec<_>>();
        let nsamp = lines.len();
        let pack = |rows: Vec<Vec<f64>>| super::Packed::from_channels(&rows, nsamp);
        let mut data = Dataset::from_packed(pack(u), pack(y), pack(mu))?.with_names(names(&ui), names(&yi), names(&mi))?;
        if let Some(c) = time_col {
            if let Some(dt) = uniform_step(&t, &lines, source_name, &header[c])? {
                data = data.with_sample_time(dt)?;
            }
        }
        Ok(CsvLoad { data, ignored, time_column: time_col.map(|c| header[c].clone()) })
    }

    /// Writes the data set as CSV (a `t` column when the sample time is
    /// known, then inputs, outputs, scheduling under their names). Values
    /// are written in Rust's shortest round-trip form: reading the file back
    /// gives bit-identical numbers. The file is written atomically (a
    /// temporary file in the same directory, renamed over `path`).
    pub fn write_csv(&self, path: &Path) -> Result<()> {
        crate::output::atomic_write(path, |w| self.write_csv_to(w))
    }

    /// Writes the CSV text to any writer (see [`Dataset::write_csv`]).
    pub fn write_csv_to<W: Write + ?Sized>(&self, w: &mut W) -> std::io::Result<()> {
        let mut cols: Vec<&str> = Vec::new();
        if self.sample_time.is_some() {
            cols.push("t");
        }
        cols.extend(self.input_names.iter().map(|s| s.as_str()));
        cols.extend(self.output_names.iter().map(|s| s.as_str()));
        cols.extend(self.scheduling_names.iter().map(|s| s.as_str()));
        writeln!(w, "{}", cols.join(","))?;
        let mut line = String::new();
        for k in 0..self.samples() {
            line.clear();
            let mut first = true;
            let mut push = |v: f64, line: &mut String| {
                if !first {
                    line.push(',');
                }
                first = false;
                line.push_str(&format!("{v}"));
            };
            if let Some(dt) = self.sample_time {
                push(k as f64 * dt, &mut line);
            }
            for m in [self.u.as_ref(), self.y.as_ref(), self.mu.as_ref()] {
                for i in 0..m.nrows() {
                    push(m[(i, k)], &mut line);
                }
            }
            writeln!(w, "{line}")?;
        }
        Ok(())
    }

    /// Builds a data set from an output matrix alone (used by `simulate` to
    /// write its result under the model's output names).
    pub fn outputs_only(y: Mat<f64>, names: Vec<String>, sample_time: Option<f64>) -> Result<Self> {
        let n = y.ncols();
        let mut d = Dataset::new(Mat::zeros(0, n), y, None)?;
        d.output_names = names;
        d.sample_time = sample_time;
        Ok(d)
    }
}

/// The header's delimiter: a comma, or else a semicolon or a tab when the
/// first line has one and no comma.
fn delimiter_of(head: &[u8]) -> u8 {
    let first_line = head.split(|&b| b == b'\n').next().unwrap_or(&[]);
    let count = |c: u8| first_line.iter().filter(|&&b| b == c).count();
    if count(b',') == 0 && count(b';') > 0 {
        b';'
    } else if count(b',') == 0 && count(b'\t') > 0 {
        b'\t'
    } else {
        b','
    }
}

/// The sample time of a time column `t` (read from the file's `lines`):
/// its step, which must be positive and the same to 1e-6 throughout;
/// `None` for fewer than two samples.
fn uniform_step(t: &[f64], lines: &[u64], source_name: &str, column: &str) -> Result<Option<f64>> {
    if t.len() < 2 {
        return Ok(None);
    }
    let first = t[1] - t[0];
    for k in 1..t.len() {
        let step = t[k] - t[k - 1];
        if !(first > 0.0) || (step - first).abs() > 1e-6 * first.abs() {
            return Err(Error::NonUniformTime {
                source_name: source_name.into(),
                column: column.to_string(),
                line: lines[k],
                step,
                first_step: first,
            });
        }
    }
    Ok(Some(first))
}
