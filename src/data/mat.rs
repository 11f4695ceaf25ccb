//! MATLAB MAT-files, level 5 (what MATLAB's `save` writes by default with
//! `-v7`, and `-v6` uncompressed; SciPy's `savemat`), the subset that holds
//! real numeric matrices: reading named double or single matrices, and
//! writing double matrices and a char header.
//!
//! A level-5 file is a 128-byte header (text, a version word 0x0100 and the
//! endian indicator "IM" or "MI") followed by data elements. Each element is
//! an 8-byte tag (type, byte count; or a 4-byte "small" tag holding up to 4
//! bytes of data) and its data padded to 8 bytes. A variable is a
//! `miMATRIX` element holding array flags (the class), dimensions, the name
//! and the real (and imaginary) part; MATLAB may store a double matrix's
//! values as a narrower integer type when they fit, so every numeric type
//! is read as f64. `-v7` compresses each variable into a `miCOMPRESSED`
//! element (zlib). `-v7.3` files are HDF5 and are refused with how to save
//! them instead.

use crate::error::{Error, Result};
use std::io::Read;

const MI_INT8: u32 = 1;
const MI_UINT8: u32 = 2;
const MI_INT16: u32 = 3;
const MI_UINT16: u32 = 4;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_SINGLE: u32 = 7;
const MI_DOUBLE: u32 = 9;
const MI_INT64: u32 = 12;
const MI_UINT64: u32 = 13;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;
const MI_UTF8: u32 = 16;
const MI_UTF16: u32 = 17;
const MI_UTF32: u32 = 18;

const MX_CHAR: u8 = 4;
const MX_DOUBLE: u8 = 6;
const MX_SINGLE: u8 = 7;

/// One variable of a MAT-file: its name, dimensions and class, and for a
/// real double or single matrix its values (column-major).
#[derive(Clone, Debug, PartialEq)]
pub struct MatVar {
    /// The variable's name.
    pub name: String,
    /// Its dimensions (rows, columns, …).
    pub dims: Vec<usize>,
    /// What it holds: `Ok(values)` for a real double or single matrix, or
    /// `Err(what)` naming what it is instead ("a complex matrix", "an int32
    /// matrix", "a struct", …).
    pub values: std::result::Result<Vec<f64>, String>,
    /// A char array's characters, column by column (a row vector's text);
    /// `None` for every other class.
    pub text: Option<String>,
}

fn bad(file: &str, why: impl std::fmt::Display) -> Error {
    Error::DataFile { source_name: file.to_string(), message: format!("not a readable MAT-file: {why}") }
}

#[derive(Clone)]
struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
    big: bool,
}

impl<'a> Cursor<'a> {
    fn u32(&mut self) -> Option<u32> {
        let b: [u8; 4] = self.bytes.get(self.pos..self.pos + 4)?.try_into().ok()?;
        self.pos += 4;
        Some(if self.big { u32::from_be_bytes(b) } else { u32::from_le_bytes(b) })
    }

    /// The next element: (type, data).
    fn element(&mut self) -> Option<(u32, &'a [u8])> {
        let first = self.u32()?;
        if first >> 16 != 0 {
            // Small data element: the byte count in the upper half, the data in the next 4 bytes.
            let (ty, n) = (first & 0xffff, (first >> 16) as usize);
            let data = self.bytes.get(self.pos..self.pos + n.min(4))?;
            self.pos += 4;
            return Some((ty, data));
        }
        let n = self.u32()? as usize;
        let data = self.bytes.get(self.pos..self.pos.checked_add(n)?)?;
        // Compressed elements are not padded; the others to 8 bytes.
        self.pos += if first == MI_COMPRESSED { n } else { n.next_multiple_of(8) };
        Some((first, data))
    }
}

/// The values of a numeric element as f64.
fn numbers(ty: u32, data: &[u8], big: bool) -> Option<Vec<f64>> {
    macro_rules! read {
        ($t:ty, $n:expr) => {
            data.chunks_exact($n)
                .map(|c| {
                    let b = c.try_into().unwrap();
                    (if big { <$t>::from_be_bytes(b) } else { <$t>::from_le_bytes(b) }) as f64
                })
                .collect()
        };
    }
    Some(match ty {
        MI_DOUBLE => read!(f64, 8),
        MI_SINGLE => read!(f32, 4),
        MI_INT8 => data.iter().map(|&b| b as i8 as f64).collect(),
        MI_UINT8 => data.iter().map(|&b| b as f64).collect(),
        MI_INT16 => read!(i16, 2),
        MI_UINT16 => read!(u16, 2),
        MI_INT32 => read!(i32, 4),
        MI_UINT32 => read!(u32, 4),
        MI_INT64 => read!(i64, 8),
        MI_UINT64 => read!(u64, 8),
        _ => return None,
    })
}

fn class_name(class: u8) -> &'static str {
    match class {
        1 => "a cell array",
        2 => "a struct",
        3 => "an object",
        4 => "a char array",
        5 => "a sparse matrix",
        8 => "an int8 matrix",
        9 => "a uint8 matrix",
        10 => "an int16 matrix",
        11 => "a uint16 matrix",
        12 => "an int32 matrix",
        13 => "a uint32 matrix",
        14 => "an int64 matrix",
        15 => "a uint64 matrix",
        _ => "an unsupported MATLAB type",
    }
}

/// One `miMATRIX` element's variable.
fn variable(data: &[u8], big: bool, file: &str) -> Result<MatVar> {
    let mut c = Cursor { bytes: data, pos: 0, big };
    let (ty, flags) = c.element().ok_or_else(|| bad(file, "a variable without array flags"))?;
    if ty != MI_UINT32 || flags.len() < 4 {
        return Err(bad(file, "a variable without array flags"));
    }
    let word = if big { u32::from_be_bytes(flags[..4].try_into().unwrap()) } else { u32::from_le_bytes(flags[..4].try_into().unwrap()) };
    let (class, complex, logical) = ((word & 0xff) as u8, word & 0x800 != 0, word & 0x200 != 0);
    let (_, dims) = c.element().ok_or_else(|| bad(file, "a variable without dimensions"))?;
    let dims: Vec<usize> = numbers(MI_INT32, dims, big).unwrap_or_default().into_iter().map(|d| d as usize).collect();
    let (_, name) = c.element().ok_or_else(|| bad(file, "a variable without a name"))?;
    let name = String::from_utf8_lossy(name).trim_end_matches('\0').to_string();
    let text = if class == MX_CHAR && !complex {
        c.clone().element().map(|(ty, data)| match ty {
            // MATLAB writes chars as miUINT16, Octave as miUTF16: code units of UTF-16.
            MI_UINT16 | MI_UTF16 => {
                let units: Vec<u16> = numbers(MI_UINT16, data, big).unwrap_or_default().into_iter().map(|v| v as u16).collect();
                char::decode_utf16(units).map(|c| c.unwrap_or(char::REPLACEMENT_CHARACTER)).collect()
            }
            MI_UTF32 => numbers(MI_UINT32, data, big)
                .unwrap_or_default()
                .into_iter()
                .map(|v| char::from_u32(v as u32).unwrap_or(char::REPLACEMENT_CHARACTER))
                .collect(),
            _ => String::from_utf8_lossy(data).into_owned(),
        })
    } else {
        None
    };
    let values = if logical {
        Err("a logical array".to_string())
    } else if complex {
        Err("a complex matrix".to_string())
    } else if class != MX_DOUBLE && class != MX_SINGLE {
        Err(class_name(class).to_string())
    } else {
        let (ty, real) = c.element().ok_or_else(|| bad(file, format!("variable '{name}' has no values")))?;
        let v = numbers(ty, real, big).ok_or_else(|| bad(file, format!("variable '{name}': unknown data type {ty}")))?;
        if v.len() != dims.iter().product::<usize>() {
            return Err(bad(file, format!("variable '{name}': {} values for dimensions {dims:?}", v.len())));
        }
        Ok(v)
    };
    Ok(MatVar { name, dims, values, text })
}

/// The variables of a level-5 MAT-file's bytes; `file` names it in errors.
pub fn read_mat(bytes: &[u8], file: &str) -> Result<Vec<MatVar>> {
    if bytes.len() < 128 {
        return Err(bad(file, "shorter than the 128-byte header"));
    }
    let text = String::from_utf8_lossy(&bytes[..116]);
    if text.starts_with("MATLAB 7.3") || bytes.get(512..520) == Some(b"\x89HDF\r\n\x1a\n") {
        return Err(Error::DataFile {
            source_name: file.to_string(),
            message:
                "a MATLAB v7.3 (HDF5) MAT-file, which lpvsid does not read; save it as version 7 instead: save(file, 'u', 'y', 'mu', '-v7')"
                    .into(),
        });
    }
    let big = match &bytes[126..128] {
        b"IM" => false,
        b"MI" => true,
        _ => return Err(bad(file, "no MATLAB level-5 header (endian indicator missing)")),
    };
    let mut out = Vec::new();
    let mut c = Cursor { bytes, pos: 128, big };
    while c.pos + 8 <= bytes.len() {
        let (ty, data) = c.element().ok_or_else(|| bad(file, "a data element runs past the end of the file"))?;
        match ty {
            MI_MATRIX => out.push(variable(data, big, file)?),
            MI_COMPRESSED => {
                let mut inflated = Vec::new();
                flate2::read::ZlibDecoder::new(data)
                    .read_to_end(&mut inflated)
                    .map_err(|e| bad(file, format!("a compressed variable: {e}")))?;
                let mut inner = Cursor { bytes: &inflated, pos: 0, big };
                while inner.pos + 8 <= inflated.len() {
                    let Some((ty, data)) = inner.element() else { break };
                    if ty == MI_MATRIX {
                        out.push(variable(data, big, file)?);
                    }
                }
            }
            _ => {}
        }
    }
    Ok(out)
}

fn tag(out: &mut Vec<u8>, ty: u32, n: usize) {
    out.extend_from_slice(&ty.to_le_bytes());
    out.extend_from_slice(&(n as u32).to_le_bytes());
}

fn pad(out: &mut Vec<u8>) {
    while !out.len().is_multiple_of(8) {
        out.push(0);
    }
}

/// One variable to write: a real double matrix (column-major values) or a
/// char row.
#[derive(Clone, Debug)]
pub enum MatValue {
    /// A rows × cols double matrix, values column by column.
    Matrix {
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
        /// rows·cols values, column-major.
        values: Vec<f64>,
    },
    /// A char row vector (ASCII).
    Text(String),
}

/// A level-5 MAT-file (uncompressed, little-endian) holding `vars`, with
/// `header` in the file's descriptive text (up to 116 bytes).
pub fn write_mat(header: &str, vars: &[(&str, MatValue)]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut text = header.as_bytes().to_vec();
    text.resize(116, b' ');
    out.extend_from_slice(&text);
    out.extend_from_slice(&[0u8; 8]);
    out.extend_from_slice(&0x0100u16.to_le_bytes());
    out.extend_from_slice(b"IM");
    for (name, value) in vars {
        let mut m = Vec::new();
        let (class, rows, cols) = match value {
            MatValue::Matrix { rows, cols, .. } => (MX_DOUBLE, *rows, *cols),
            MatValue::Text(s) => (MX_CHAR, 1, s.len()),
        };
        tag(&mut m, MI_UINT32, 8);
        m.extend_from_slice(&(class as u32).to_le_bytes());
        m.extend_from_slice(&0u32.to_le_bytes());
        tag(&mut m, MI_INT32, 8);
        m.extend_from_slice(&(rows as i32).to_le_bytes());
        m.extend_from_slice(&(cols as i32).to_le_bytes());
        tag(&mut m, MI_INT8, name.len());
        m.extend_from_slice(name.as_bytes());
        pad(&mut m);
        match value {
            MatValue::Matrix { values, .. } => {
                tag(&mut m, MI_DOUBLE, values.len() * 8);
                for v in values {
                    m.extend_from_slice(&v.to_le_bytes());
                }
            }
            MatValue::Text(s) => {
                tag(&mut m, MI_UTF8, s.len());
                m.extend_from_slice(s.as_bytes());
            }
        }
        pad(&mut m);
        tag(&mut out, MI_MATRIX, m.len());
        out.extend_from_slice(&m);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What the writer writes, the reader reads back (the SciPy round trip
    /// is in the Python tests).
    #[test]
    fn round_trip() {
        let bytes = write_mat(
            "MATLAB 5.0 MAT-file, lpvsid test",
            &[
                ("A", MatValue::Matrix { rows: 2, cols: 3, values: vec![1.0, 2.0, 3.0, 4.0, 5.0, -6.5] }),
                ("info", MatValue::Text("hi".into())),
            ],
        );
        let vars = read_mat(&bytes, "t.mat").unwrap();
        assert_eq!(vars[0], MatVar { name: "A".into(), dims: vec![2, 3], values: Ok(vec![1.0, 2.0, 3.0, 4.0, 5.0, -6.5]), text: None });
        assert_eq!(vars[1].name, "info");
        assert!(vars[1].values.is_err());
        assert_eq!(vars[1].text.as_deref(), Some("hi"));
    }
}
