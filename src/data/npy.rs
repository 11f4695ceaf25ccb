//! NumPy's `.npy` arrays and `.npz` archives of them (`numpy.save`,
//! `numpy.savez`, `numpy.savez_compressed`): reading float arrays, writing
//! float64 arrays.
//!
//! A `.npy` file is the magic `\x93NUMPY`, a version (1.0, 2.0 or 3.0), the
//! length of a header that is a Python dict literal — `{'descr': '<f8',
//! 'fortran_order': False, 'shape': (1000, 3), }` — and the raw values in C
//! (row-major) or Fortran (column-major) order. A `.npz` file is a zip
//! archive of `.npy` files, one per named array (`u.npy`, `y.npy`, …).

use crate::error::{Error, Result};
use std::io::{Read, Write};

/// One array: its shape and values in row-major (C) order, or what it is
/// instead of a real float array.
#[derive(Clone, Debug, PartialEq)]
pub struct NpyArray {
    /// The shape.
    pub shape: Vec<usize>,
    /// The values, row-major; `Err(what)` for an array that is not real
    /// floating point ("a complex array", "an integer array (<i8)", …).
    pub values: std::result::Result<Vec<f64>, String>,
    /// For an array of strings (NumPy's `<U…`), its strings, row-major.
    pub strings: Option<Vec<String>>,
}

fn bad(file: &str, why: impl std::fmt::Display) -> Error {
    Error::DataFile { source_name: file.to_string(), message: format!("not a readable .npy array: {why}") }
}

/// The value of `key` in the header's dict literal.
fn field<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let i = header.find(&format!("'{key}'"))? + key.len() + 2;
    let rest = header[i..].trim_start().strip_prefix(':')?.trim_start();
    let end = if rest.starts_with('(') { rest.find(')')? + 1 } else { rest.find([',', '}'])? };
    Some(rest[..end].trim())
}

/// Reads one `.npy` array from its bytes.
pub fn read_npy(bytes: &[u8], file: &str) -> Result<NpyArray> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad(file, "no NumPy magic"));
    }
    let (len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize, 12),
        v => return Err(bad(file, format!("format version {v}"))),
    };
    let header = std::str::from_utf8(bytes.get(start..start + len).ok_or_else(|| bad(file, "the header runs past the end"))?)
        .map_err(|_| bad(file, "a header that is not text"))?;
    let descr = field(header, "descr").ok_or_else(|| bad(file, "no 'descr' in the header"))?.trim_matches(['\'', '"']);
    let fortran = field(header, "fortran_order").ok_or_else(|| bad(file, "no 'fortran_order' in the header"))? == "True";
    let shape: Vec<usize> = field(header, "shape")
        .ok_or_else(|| bad(file, "no 'shape' in the header"))?
        .trim_matches(['(', ')'])
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>().map_err(|_| bad(file, format!("shape entry '{s}'"))))
        .collect::<Result<_>>()?;
    let data = &bytes[start + len..];
    let count: usize = shape.iter().product();
    let (kind, size) = (descr.chars().nth(1).unwrap_or('?'), descr.get(2..).and_then(|s| s.parse::<usize>().ok()).unwrap_or(0));
    let big = descr.starts_with('>');
    let values = match (kind, size) {
        ('f', 8) | ('f', 4) => {
            if data.len() < count * size {
                return Err(bad(file, format!("{} bytes of data for shape {shape:?} of {descr}", data.len())));
            }
            let v: Vec<f64> = data[..count * size]
                .chunks_exact(size)
                .map(|c| match (size, big) {
                    (8, false) => f64::from_le_bytes(c.try_into().unwrap()),
                    (8, true) => f64::from_be_bytes(c.try_into().unwrap()),
                    (_, false) => f32::from_le_bytes(c.try_into().unwrap()) as f64,
                    (_, true) => f32::from_be_bytes(c.try_into().unwrap()) as f64,
                })
                .collect();
            Ok(if fortran && shape.len() == 2 { transpose_fortran(&v, shape[0], shape[1]) } else { v })
        }
        ('U', n) if n > 0 && data.len() >= count * n * 4 => {
            let strings = data[..count * n * 4]
                .chunks_exact(n * 4)
                .map(|c| {
                    c.chunks_exact(4)
                        .map(|b| u32::from_le_bytes(b.try_into().unwrap()))
                        .take_while(|&v| v != 0)
                        .filter_map(char::from_u32)
                        .collect::<String>()
                })
                .collect();
            return Ok(NpyArray { shape, values: Err(format!("an array of strings ({descr})")), strings: Some(strings) });
        }
        ('c', _) => Err(format!("a complex array ({descr})")),
        ('i', _) | ('u', _) => Err(format!("an integer array ({descr})")),
        ('b', _) => Err(format!("a boolean array ({descr})")),
        _ => Err(format!("an array of {descr}")),
    };
    Ok(NpyArray { shape, values, strings: None })
}

/// Column-major rows × cols values in row-major order.
fn transpose_fortran(v: &[f64], rows: usize, cols: usize) -> Vec<f64> {
    (0..rows * cols).map(|k| v[(k % cols) * rows + k / cols]).collect()
}

/// A float64 `.npy` file (version 1.0, C order) of `values` (row-major) with `shape`.
pub fn write_npy(shape: &[usize], values: &[f64]) -> Vec<u8> {
    let dims = match shape {
        [n] => format!("({n},)"),
        _ => format!("({})", shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")),
    };
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {dims}, }}");
    // The header, with its 10-byte preamble, padded to a multiple of 64 and ended by a newline.
    while !(10 + header.len() + 1).is_multiple_of(64) {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// The arrays of a `.npz` archive, by name (the member name without `.npy`).
pub fn read_npz(bytes: &[u8], file: &str) -> Result<Vec<(String, NpyArray)>> {
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes))
        .map_err(|e| Error::DataFile { source_name: file.to_string(), message: format!("not a readable .npz archive: {e}") })?;
    let mut out = Vec::new();
    for i in 0..zip.len() {
        let mut member = zip
            .by_index(i)
            .map_err(|e| Error::DataFile { source_name: file.to_string(), message: format!("not a readable .npz archive: {e}") })?;
        let name = member.name().trim_end_matches(".npy").to_string();
        let mut data = Vec::new();
        member
            .read_to_end(&mut data)
            .map_err(|e| Error::DataFile { source_name: file.to_string(), message: format!("member {name}: {e}") })?;
        out.push((name.clone(), read_npy(&data, &format!("{file}: {name}"))?));
    }
    Ok(out)
}

/// A `.npz` archive (stored, uncompressed) of float64 arrays: (name, shape, row-major values).
pub fn write_npz(arrays: &[(&str, Vec<usize>, Vec<f64>)]) -> Result<Vec<u8>> {
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut zip = zip::ZipWriter::new(&mut buf);
        let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
        for (name, shape, values) in arrays {
            zip.start_file(format!("{name}.npy"), opts).map_err(|e| Error::Numerical(format!("writing .npz: {e}")))?;
            zip.write_all(&write_npy(shape, values)).map_err(|e| Error::Numerical(format!("writing .npz: {e}")))?;
        }
        zip.finish().map_err(|e| Error::Numerical(format!("writing .npz: {e}")))?;
    }
    Ok(buf.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_round_trip_and_fortran_order() {
        let bytes = write_npy(&[2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        // The header (preamble included) is padded to a multiple of 64 bytes; 6 values follow.
        let header = bytes.len() - 48;
        assert_eq!(header % 64, 0);
        let a = read_npy(&bytes, "t.npy").unwrap();
        assert_eq!(a, NpyArray { shape: vec![2, 3], values: Ok(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]), strings: None });
        // The same matrix stored column-major.
        let at = bytes.windows(5).position(|w| w == b"False").unwrap();
        let mut f = [&bytes[..at], b"True ", &bytes[at + 5..header]].concat();
        for v in [1.0f64, 4.0, 2.0, 5.0, 3.0, 6.0] {
            f.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(read_npy(&f, "f.npy").unwrap().values, Ok(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]));
    }

    #[test]
    fn npz_round_trip() {
        let z = write_npz(&[("u", vec![3], vec![1.0, 2.0, 3.0]), ("y", vec![3, 1], vec![4.0, 5.0, 6.0])]).unwrap();
        let arrays = read_npz(&z, "t.npz").unwrap();
        assert_eq!(arrays[0].0, "u");
        assert_eq!(arrays[1].1.shape, vec![3, 1]);
    }
}
