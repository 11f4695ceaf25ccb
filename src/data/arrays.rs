//! Data sets from named arrays: NumPy `.npz` archives and MATLAB `.mat`
//! (level 5) files holding `u`, `y` and `mu` (each samples × channels or
//! channels × samples; a vector is one channel). [`Dataset::read_file`]
//! reads any data file the CLI accepts, telling the formats apart by their
//! first bytes.
//!
//! Orientation: the samples are the longer side of `y` (a record has more
//! samples than channels); `u` and `mu` are read along the side that
//! matches `y`'s sample count. The orientation found is returned as a note.

use super::{CsvColumns, CsvLoad, Dataset};
use crate::error::{Error, Result};
use faer::Mat;
use std::path::Path;

/// One named array: its name, (rows, cols) and a value accessor's backing:
/// values row-major, or what it is instead of a real float array.
struct Named {
    name: String,
    rows: usize,
    cols: usize,
    /// Row-major values, or what the array is instead.
    values: std::result::Result<Vec<f64>, String>,
    /// The array's shape as the file gives it, for messages.
    shape: String,
}

/// A data set read from named arrays, with notes for the user.
#[derive(Clone, Debug)]
pub struct ArraysLoad {
    /// The data.
    pub data: Dataset,
    /// Arrays of the file that were not used.
    pub ignored: Vec<String>,
    /// How the arrays were read: "u, y, mu read as samples × channels".
    pub orientation: String,
}

fn file_error(file: &str, message: impl Into<String>) -> Error {
    Error::DataFile { source_name: file.to_string(), message: message.into() }
}

/// The variable name that a column option picks: the single name given, the
/// default, or none (`Some(vec![])`).
fn pick(option: &Option<Vec<String>>, default: &str, field: &str, file: &str) -> Result<Option<String>> {
    match option {
        None => Ok(Some(default.to_string())),
        Some(v) if v.is_empty() => Ok(None),
        Some(v) if v.len() == 1 => Ok(Some(v[0].clone())),
        Some(v) => Err(file_error(file, format!("`{field}` names arrays, one per signal: {} given ({})", v.len(), v.join(", ")))),
    }
}

fn load(arrays: Vec<Named>, file: &str, columns: &CsvColumns) -> Result<ArraysLoad> {
    let names: Vec<String> = arrays.iter().map(|a| a.name.clone()).collect();
    let find = |name: &str| arrays.iter().find(|a| a.name == name);
    let y_name = pick(&columns.outputs, "y", "outputs", file)?
        .ok_or_else(|| file_error(file, "the outputs are required (`outputs` names their array)"))?;
    let y = find(&y_name).ok_or_else(|| {
        file_error(
            file,
            format!(
                "no array named '{y_name}' (the outputs); the file holds: {}",
                if names.is_empty() { "nothing".into() } else { names.join(", ") }
            ),
        )
    })?;
    let u_name = pick(&columns.inputs, "u", "inputs", file)?;
    let mu_name = pick(&columns.scheduling, "mu", "scheduling", file)?;
    // A default name that is absent means no such signal; a name given must exist.
    let get = |name: &Option<String>, given: bool| -> Result<Option<&Named>> {
        match name {
            None => Ok(None),
            Some(n) => match find(n) {
                Some(a) => Ok(Some(a)),
                None if !given => Ok(None),
                None => Err(file_error(file, format!("no array named '{n}'; the file holds: {}", names.join(", ")))),
            },
        }
    };
    let u = get(&u_name, columns.inputs.is_some())?;
    let mu = get(&mu_name, columns.scheduling.is_some())?;
    for a in [Some(y), u, mu].into_iter().flatten() {
        if let Err(what) = &a.values {
            return Err(file_error(file, format!("array '{}' is {what}; lpvsid reads real float64 (or float32) arrays", a.name)));
        }
    }
    let n = y.rows.max(y.cols);
    let channels_first = y.cols == n && y.rows != n;
    let matrix = |a: &Named| -> Result<Mat<f64>> {
        let v = a.values.as_ref().expect("checked above");
        // Samples along the side that matches y's; rows first where both do.
        if a.rows == n {
            Ok(Mat::from_fn(a.cols, n, |i, k| v[k * a.cols + i]))
        } else if a.cols == n {
            Ok(Mat::from_fn(a.rows, n, |i, k| v[i * a.cols + k]))
        } else {
            Err(file_error(
                file,
                format!("array '{}' has shape {}, which has no side of {n} samples (the length of '{}')", a.name, a.shape, y.name),
            ))
        }
    };
    let y_m = matrix(y)?;
    let u_m = match u {
        Some(a) => matrix(a)?,
        None => Mat::zeros(0, n),
    };
    let mu_m = mu.map(matrix).transpose()?;
    let used: Vec<&str> = [u, Some(y), mu].into_iter().flatten().map(|a| a.name.as_str()).collect();
    let ignored = names.iter().filter(|n| !used.contains(&n.as_str())).cloned().collect();
    let data = Dataset::new(u_m, y_m, mu_m).map_err(|e| e.in_file(file))?;
    let orientation =
        format!("{} read as {} ({n} samples)", used.join(", "), if channels_first { "channels × samples" } else { "samples × channels" });
    Ok(ArraysLoad { data, ignored, orientation })
}

/// The table form of an `.npz` archive: one 2-D float array and one array
/// of strings naming its columns, and no `y`. Read as the CSV text it
/// stands for (numbers in Rust's shortest round-trip form, so the values
/// are exactly the archive's), so that every column rule of CSV applies.
fn named_table(raw: &[(String, super::npy::NpyArray)], file: &str, columns: &CsvColumns) -> Result<Option<ArraysLoad>> {
    if raw.iter().any(|(n, _)| n == "y") {
        return Ok(None);
    }
    let names: Vec<&(String, super::npy::NpyArray)> = raw.iter().filter(|(_, a)| a.strings.is_some()).collect();
    let tables: Vec<&(String, super::npy::NpyArray)> = raw.iter().filter(|(_, a)| a.values.is_ok() && a.shape.len() == 2).collect();
    let ([(names_name, names)], [(table_name, table)]) = (names.as_slice(), tables.as_slice()) else { return Ok(None) };
    let header = names.strings.as_ref().expect("filtered");
    let (rows, cols) = (table.shape[0], table.shape[1]);
    if header.len() != cols {
        return Err(file_error(file, format!("'{names_name}' names {} columns, but '{table_name}' has {cols}", header.len())));
    }
    let values = table.values.as_ref().expect("filtered");
    let mut text = header.join(",");
    for r in 0..rows {
        text.push('\n');
        text.push_str(&values[r * cols..(r + 1) * cols].iter().map(|v| v.to_string()).collect::<Vec<_>>().join(","));
    }
    text.push('\n');
    let load = Dataset::parse_csv(text.as_bytes(), file, columns)?;
    let orientation = format!("'{table_name}' read as a table whose columns '{names_name}' names ({rows} samples)");
    Ok(Some(ArraysLoad { data: load.data, ignored: load.ignored, orientation }))
}

impl Dataset {
    /// Reads a data set from a NumPy `.npz` archive's bytes (arrays `u`,
    /// `y`, `mu`, or those that `columns` names, one array per signal).
    ///
    /// An archive without `y` that holds one 2-D float array and one array
    /// of strings (`numpy.savez(path, data=table, names=np.array(["u1",
    /// "y1", "mu1"]))`) is read as a table whose columns the strings name,
    /// exactly as a CSV with that header.
    pub fn parse_npz(bytes: &[u8], source_name: &str, columns: &CsvColumns) -> Result<ArraysLoad> {
        let raw = super::npy::read_npz(bytes, source_name)?;
        if let Some(load) = named_table(&raw, source_name, columns)? {
            return Ok(load);
        }
        let arrays = raw
            .into_iter()
            .map(|(name, a)| {
                let (rows, cols) = match a.shape.as_slice() {
                    [n] => Ok((*n, 1)),
                    [r, c] => Ok((*r, *c)),
                    s => Err(file_error(
                        source_name,
                        format!("array '{name}' has {} dimensions; lpvsid reads vectors and matrices", s.len()),
                    )),
                }?;
                Ok(Named { shape: format!("{:?}", a.shape), name, rows, cols, values: a.values })
            })
            .collect::<Result<Vec<_>>>()?;
        load(arrays, source_name, columns)
    }

    /// Reads a data set from a MATLAB level-5 `.mat` file's bytes (variables
    /// `u`, `y`, `mu`, or those that `columns` names).
    pub fn parse_mat(bytes: &[u8], source_name: &str, columns: &CsvColumns) -> Result<ArraysLoad> {
        let arrays = super::mat::read_mat(bytes, source_name)?
            .into_iter()
            .map(|v| {
                let (rows, cols) = match v.dims.as_slice() {
                    [r, c] => Ok((*r, *c)),
                    d => Err(file_error(
                        source_name,
                        format!("variable '{}' has {} dimensions; lpvsid reads vectors and matrices", v.name, d.len()),
                    )),
                }?;
                // MATLAB stores column-major: make it row-major.
                let values = v.values.map(|col| (0..rows * cols).map(|k| col[(k % cols) * rows + k / cols]).collect());
                Ok(Named { shape: format!("{rows}×{cols}"), name: v.name, rows, cols, values })
            })
            .collect::<Result<Vec<_>>>()?;
        load(arrays, source_name, columns)
    }

    /// Reads any data file the command line accepts: CSV text, a NumPy
    /// `.npz` archive or a MATLAB `.mat` file, told apart by their first
    /// bytes. The note says how arrays were read (orientation), if any.
    pub fn read_file(path: &Path, columns: &CsvColumns) -> Result<(CsvLoad, Option<String>)> {
        let name = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let arrays = if bytes.starts_with(b"PK\x03\x04") {
            Some(Dataset::parse_npz(&bytes, &name, columns)?)
        } else if bytes.starts_with(b"MATLAB") && bytes.len() >= 128 {
            Some(Dataset::parse_mat(&bytes, &name, columns)?)
        } else if bytes.starts_with(b"\x93NUMPY") {
            return Err(file_error(
                &name,
                "a NumPy .npy file holds one array; save the signals together as named arrays: numpy.savez(path, u=u, y=y, mu=mu)",
            ));
        } else {
            None
        };
        match arrays {
            Some(a) => Ok((CsvLoad { data: a.data, ignored: a.ignored, time_column: None }, Some(a.orientation))),
            None => Ok((Dataset::parse_csv(bytes.as_slice(), &name, columns)?, None)),
        }
    }
}
