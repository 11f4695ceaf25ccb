//! NumPy `.npz` and MATLAB `.mat` data files: the same numbers identify to
//! the same model as their CSV, and each bad file of the catalogue gets a
//! one-line error naming the file and what to do (the SciPy and NumPy
//! round trips are in python/tests/).

mod common;

use lpvsid::cases::Verdult;
use lpvsid::data::mat::{read_mat, write_mat, MatValue};
use lpvsid::data::npy::{write_npy, write_npz};
use lpvsid::data::CsvColumns;
use lpvsid::identify::{identify, LpvParams, Order};
use lpvsid::{Dataset, Error};

/// Samples × channels, row-major, of a channels × samples matrix.
fn rows(m: faer::MatRef<'_, f64>) -> Vec<f64> {
    (0..m.ncols()).flat_map(|k| (0..m.nrows()).map(move |i| m[(i, k)])).collect()
}

/// Channels × samples, column-major (MATLAB's order) = samples-major rows.
fn mat_of(m: faer::MatRef<'_, f64>) -> MatValue {
    MatValue::Matrix { rows: m.nrows(), cols: m.ncols(), values: rows(m) }
}

fn params() -> LpvParams {
    LpvParams::opt(3, 3).order(Order::Fixed(4))
}

/// The CSV, the .npz (samples × channels) and the .mat (channels × samples)
/// of one data set give bit-identical models.
#[test]
fn npz_and_mat_identify_to_the_csv_model() {
    let d = Verdult::builtin().generate(600, Some(40.0), 2).unwrap().train;
    let csv = common::temp_file("formats.csv", "");
    d.write_csv(&csv).unwrap();
    let (from_csv, _) = Dataset::read_file(&csv, &CsvColumns::default()).unwrap();
    let want = identify(&from_csv.data, &params()).unwrap().model.to_json();
    let npz = write_npz(&[
        ("u", vec![d.samples(), d.inputs()], rows(d.u())),
        ("y", vec![d.samples(), d.outputs()], rows(d.y())),
        ("mu", vec![d.samples(), d.scheduling()], rows(d.mu())),
    ])
    .unwrap();
    let a = Dataset::parse_npz(&npz, "d.npz", &CsvColumns::default()).unwrap();
    assert_eq!(a.orientation, "u, y, mu read as samples × channels (600 samples)");
    assert_eq!(identify(&a.data, &params()).unwrap().model.to_json(), want);
    let mat = write_mat("MATLAB 5.0 MAT-file, test", &[("u", mat_of(d.u())), ("y", mat_of(d.y())), ("mu", mat_of(d.mu()))]);
    let b = Dataset::parse_mat(&mat, "d.mat", &CsvColumns::default()).unwrap();
    assert_eq!(b.orientation, "u, y, mu read as channels × samples (600 samples)");
    assert_eq!(identify(&b.data, &params()).unwrap().model.to_json(), want);
    // Variables named by the column options.
    let named = write_mat("MATLAB 5.0 MAT-file, test", &[("inp", mat_of(d.u())), ("out", mat_of(d.y())), ("sched", mat_of(d.mu()))]);
    let cols = CsvColumns {
        inputs: Some(vec!["inp".into()]),
        outputs: Some(vec!["out".into()]),
        scheduling: Some(vec!["sched".into()]),
        ..Default::default()
    };
    assert_eq!(identify(&Dataset::parse_mat(&named, "n.mat", &cols).unwrap().data, &params()).unwrap().model.to_json(), want);
}

/// An .npz archive of one table and the names of its columns reads as the
/// CSV with that header: the same data set.
#[test]
fn npz_table_with_named_columns_reads_as_its_csv() {
    let d = Verdult::builtin().generate(300, Some(40.0), 2).unwrap().train;
    let names = ["t", "u1", "u2", "y1", "y2", "y3", "mu1", "mu2", "mu3", "mu4"];
    let table: Vec<f64> = (0..d.samples())
        .flat_map(|k| {
            let mut row = vec![k as f64 * 0.01];
            row.extend((0..2).map(|i| d.u()[(i, k)]));
            row.extend((0..3).map(|i| d.y()[(i, k)]));
            row.extend((0..4).map(|i| d.mu()[(i, k)]));
            row
        })
        .collect();
    // names as NumPy's '<U3' strings: 3 UTF-32 code units each.
    let mut header = format!("{{'descr': '<U3', 'fortran_order': False, 'shape': ({},), }}", names.len());
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut names_npy = b"\x93NUMPY\x01\x00".to_vec();
    names_npy.extend_from_slice(&(header.len() as u16).to_le_bytes());
    names_npy.extend_from_slice(header.as_bytes());
    for n in names {
        let mut chars: Vec<u32> = n.chars().map(|c| c as u32).collect();
        chars.resize(3, 0);
        names_npy.extend(chars.iter().flat_map(|c| c.to_le_bytes()));
    }
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        use std::io::Write;
        let mut zw = zip::ZipWriter::new(&mut buf);
        let o = zip::write::SimpleFileOptions::default();
        zw.start_file("data.npy", o).unwrap();
        zw.write_all(&write_npy(&[d.samples(), names.len()], &table)).unwrap();
        zw.start_file("names.npy", o).unwrap();
        zw.write_all(&names_npy).unwrap();
        zw.finish().unwrap();
    }
    let a = Dataset::parse_npz(&buf.into_inner(), "table.npz", &CsvColumns::default()).unwrap();
    assert_eq!(a.orientation, "'data' read as a table whose columns 'names' names (300 samples)");
    assert_eq!((a.data.u(), a.data.y(), a.data.mu()), (d.u(), d.y(), d.mu()));
    assert_eq!(a.data.sample_time(), Some(0.01));
}

fn message(r: lpvsid::Result<impl std::fmt::Debug>) -> String {
    let e = r.unwrap_err();
    assert!(matches!(e, Error::DataFile { .. }), "{e:?}");
    let m = e.to_string();
    assert!(!m.contains('\n'), "{m}");
    m
}

/// An .npy whose header says `descr` (the data bytes do not matter: the
/// kind is refused first).
fn npy_of_kind(descr: &str) -> Vec<u8> {
    let good = write_npy(&[4, 2], &[0.0; 8]);
    let at = good.windows(5).position(|w| w == b"'<f8'").unwrap();
    [&good[..at + 1], descr.as_bytes(), &good[at + 4..]].concat()
}

#[test]
fn the_bad_file_catalogue() {
    let cols = CsvColumns::default();
    let y = ("y", vec![4, 1], vec![1.0, 2.0, 3.0, 4.0]);
    // A missing variable: named, with what the file holds.
    let z = write_npz(&[("u", vec![4, 1], vec![0.0; 4])]).unwrap();
    let m = message(Dataset::parse_npz(&z, "a.npz", &cols));
    assert!(m.starts_with("a.npz: no array named 'y' (the outputs); the file holds: u"), "{m}");
    // Wrong shapes: no side of y's length.
    let z = write_npz(&[("u", vec![3, 2], vec![0.0; 6]), y.clone()]).unwrap();
    let m = message(Dataset::parse_npz(&z, "b.npz", &cols));
    assert!(m.contains("array 'u' has shape [3, 2], which has no side of 4 samples"), "{m}");
    let z = write_npz(&[("u", vec![4, 1, 1], vec![0.0; 4]), y.clone()]).unwrap();
    assert!(message(Dataset::parse_npz(&z, "c.npz", &cols)).contains("3 dimensions"));
    // Complex and integer arrays.
    for (descr, what) in [("<c16", "a complex array (<c16)"), ("<i8", "an integer array (<i8)"), ("|b1", "a boolean array (|b1)")] {
        let bytes = {
            let mut buf = std::io::Cursor::new(Vec::new());
            let mut zw = zip::ZipWriter::new(&mut buf);
            let o = zip::write::SimpleFileOptions::default();
            use std::io::Write;
            zw.start_file("u.npy", o).unwrap();
            zw.write_all(&npy_of_kind(descr)).unwrap();
            zw.start_file("y.npy", o).unwrap();
            zw.write_all(&write_npy(&[4, 1], &[1.0, 2.0, 3.0, 4.0])).unwrap();
            zw.finish().unwrap();
            buf.into_inner()
        };
        let m = message(Dataset::parse_npz(&bytes, "k.npz", &cols));
        assert!(m.contains(&format!("array 'u' is {what}; lpvsid reads real float64")), "{m}");
    }
    // MAT-files: an int32 and a complex variable (class and flag patched
    // into a written file), a missing variable, v7.3.
    let mat = write_mat(
        "MATLAB 5.0 MAT-file, test",
        &[
            ("u", MatValue::Matrix { rows: 1, cols: 4, values: vec![0.0; 4] }),
            ("y", MatValue::Matrix { rows: 1, cols: 4, values: vec![1.0, 2.0, 3.0, 4.0] }),
        ],
    );
    // The first variable's array flags: its class byte at 128 + 8 (tag) + 8 (flags tag).
    let mut int32 = mat.clone();
    int32[144] = 12;
    assert!(message(Dataset::parse_mat(&int32, "i.mat", &cols)).contains("array 'u' is an int32 matrix"));
    let mut complex = mat.clone();
    complex[145] |= 0x08;
    assert!(message(Dataset::parse_mat(&complex, "c.mat", &cols)).contains("array 'u' is a complex matrix"));
    let only_u = write_mat("MATLAB 5.0 MAT-file, test", &[("u", MatValue::Matrix { rows: 1, cols: 4, values: vec![0.0; 4] })]);
    assert!(message(Dataset::parse_mat(&only_u, "m.mat", &cols)).contains("no array named 'y' (the outputs); the file holds: u"));
    let mut v73 = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 .".to_vec();
    v73.resize(512, b' ');
    v73.extend_from_slice(b"\x89HDF\r\n\x1a\n");
    let m = message(Dataset::parse_mat(&v73, "v73.mat", &cols));
    assert!(m.contains("v7.3 (HDF5)") && m.contains("'-v7'"), "{m}");
    assert!(read_mat(&mat[..100], "short.mat").is_err());
    // A single .npy holds one array: the error says how to save named ones.
    let npy = common::temp_file("one.npy", "");
    std::fs::write(&npy, write_npy(&[4, 2], &[0.0; 8])).unwrap();
    let m = message(Dataset::read_file(&npy, &cols));
    assert!(m.contains("numpy.savez(path, u=u, y=y, mu=mu)"), "{m}");
    // Non-finite values are refused as in CSV, naming the file.
    let z = write_npz(&[("y", vec![4, 1], vec![1.0, f64::NAN, 3.0, 4.0])]).unwrap();
    let e = Dataset::parse_npz(&z, "nan.npz", &cols).unwrap_err().to_string();
    assert!(e.starts_with("nan.npz") && !e.contains('\n'), "{e}");
}

/// The exported model files hold the PBSID toolbox's layout: A = [A1 … Am].
#[test]
fn export_layout() {
    let d = Verdult::builtin().generate(600, Some(40.0), 2).unwrap().train;
    let model = identify(&d, &params()).unwrap().model;
    let vars = read_mat(&model.to_mat(), "m.mat").unwrap();
    let a = vars.iter().find(|v| v.name == "A").unwrap();
    assert_eq!(a.dims, vec![4, 16]);
    // Column j of block i is column j of A_i.
    let values = a.values.as_ref().unwrap();
    for (i, ai) in model.a().iter().enumerate() {
        for j in 0..4 {
            for r in 0..4 {
                assert_eq!(values[(i * 4 + j) * 4 + r], ai[(r, j)]);
            }
        }
    }
    assert!(vars.iter().any(|v| v.name == "info"));
    let py = model.to_python_control();
    assert!(py.contains("def frozen_statespace(mu):") && py.contains("control.ss(a, b, c, d, DT)"));
}

/// A `.mat` model reads back as the model that was written: the matrices to
/// the bit (the file holds them as doubles), the sample time, the operating
/// point and the provenance, for LPV models with constant and varying
/// matrices, an LTI model and a refined one with offsets.
#[test]
fn mat_model_round_trip() {
    use lpvsid::model::Offsets;
    use lpvsid::study::Case;
    let d = Verdult::builtin().generate(600, Some(40.0), 2).unwrap().train;
    let identified = identify(&d, &params()).unwrap().model;
    let mut timed = Case::Bilinear.truth().unwrap();
    timed.sample_time = Some(0.08);
    let offset = timed.clone().with_offsets(Some(Offsets { u: vec![0.5], y: vec![-1.25] })).unwrap();
    let lti = identify(&d, &lpvsid::identify::LtiParams::opt(4, 4).order(Order::Fixed(4))).unwrap().model;
    let airfoil = Case::SmartAirfoil.truth().unwrap();
    for (name, model) in [("identified", identified), ("timed", timed), ("offsets", offset), ("lti", lti), ("airfoil", airfoil)] {
        let back = lpvsid::LpvModel::from_mat(&model.to_mat(), "m.mat").unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(back.to_json(), model.to_json(), "{name}");
    }
}

/// A toolbox-style file (every matrix varying, no `r`, `u0` or provenance)
/// reads with the inputs told from B and D's sizes, and where they fit
/// both a varying and a constant reading, as the toolbox writes them (m
/// blocks); a file that misses a matrix or has a wrong size is refused by
/// name.
#[test]
fn mat_model_from_the_toolbox_layout() {
    let block = |rows: usize, cols: usize, seed: f64| MatValue::Matrix {
        rows,
        cols,
        values: (0..rows * cols).map(|k| 0.01 * ((k as f64 + seed) * 0.7).sin()).collect(),
    };
    // n = 2, r = 1, l = 1, m = 2: B is 2×2 (varying), D 1×1 (constant).
    let vars = vec![
        ("A", block(2, 4, 1.0)),
        ("B", block(2, 2, 2.0)),
        ("C", block(1, 2, 3.0)),
        ("D", block(1, 1, 4.0)),
        ("K", block(2, 2, 5.0)),
        ("m", MatValue::Matrix { rows: 1, cols: 1, values: vec![2.0] }),
    ];
    let model = lpvsid::LpvModel::from_mat(&write_mat("toolbox", &vars), "tb.mat").unwrap();
    assert_eq!((model.order(), model.inputs(), model.outputs(), model.scheduling()), (2, 1, 1, 2));
    assert_eq!((model.b().len(), model.d().len(), model.k().len()), (2, 1, 2));
    // B 2×4 and D 1×4 with m = 2: two varying inputs (the toolbox's m
    // blocks), or four constant ones, which `r` says.
    let mut two = vars.clone();
    two[1] = ("B", block(2, 4, 2.0));
    two[3] = ("D", block(1, 4, 4.0));
    let varying = lpvsid::LpvModel::from_mat(&write_mat("toolbox", &two), "tb.mat").unwrap();
    assert_eq!((varying.inputs(), varying.b().len(), varying.d().len()), (2, 2, 2));
    two.push(("r", MatValue::Matrix { rows: 1, cols: 1, values: vec![4.0] }));
    let constant = lpvsid::LpvModel::from_mat(&write_mat("toolbox", &two), "tb.mat").unwrap();
    assert_eq!((constant.inputs(), constant.b().len(), constant.d().len()), (4, 1, 1));
    let mut none = vars.clone();
    none[3] = ("D", block(1, 3, 4.0));
    let e = model_message(lpvsid::LpvModel::from_mat(&write_mat("toolbox", &none), "tb.mat"));
    assert!(e.contains("tb.mat") && e.contains("fit no number of inputs") && !e.contains('\n'), "{e}");
    let e = model_message(lpvsid::LpvModel::from_mat(&write_mat("toolbox", &vars[..4]), "tb.mat"));
    assert!(e.contains("no variable `K`"), "{e}");
    let mut wrong = vars.clone();
    wrong[2] = ("C", block(1, 3, 3.0));
    let e = model_message(lpvsid::LpvModel::from_mat(&write_mat("toolbox", &wrong), "tb.mat"));
    assert!(e.contains("`C` is 1×3, expected 1×2 (constant) or 1×4 (varying)"), "{e}");
}

fn model_message(r: lpvsid::Result<lpvsid::LpvModel>) -> String {
    let e = r.unwrap_err();
    assert!(matches!(e, Error::ModelFormat(_)), "{e:?}");
    e.to_string()
}
