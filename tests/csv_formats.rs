//! What the CSV reader makes of files that are not comma-separated text:
//! semicolon- and tab-separated text is read (the header's delimiter), and
//! NumPy, MATLAB, HDF5 and other binary files are refused as what they are,
//! with one line saying how to get CSV out of them.

use lpvsid::data::CsvColumns;
use lpvsid::identify::LpvParams;
use lpvsid::{Dataset, Error};

fn parse(bytes: &[u8]) -> lpvsid::Result<Dataset> {
    Dataset::parse_csv(bytes, "data.x", &CsvColumns::default()).map(|l| l.data)
}

#[test]
fn semicolon_and_tab_separated_text_is_read() {
    let comma = parse(b"u1,y1,y2\n1,2,3\n4,5,6\n").unwrap();
    for text in [&b"u1;y1;y2\n1;2;3\n4;5;6\n"[..], &b"u1\ty1\ty2\n1\t2\t3\n4\t5\t6\n"[..]] {
        let d = parse(text).unwrap();
        assert_eq!((d.inputs(), d.outputs(), d.samples()), (1, 2, 2));
        assert_eq!(d.y(), comma.y());
        assert_eq!(d.u(), comma.u());
    }
}

#[test]
fn binary_files_are_named_not_parsed() {
    let mut npy = b"\x93NUMPY\x01\x00v\x00{'descr': '<f8', 'fortran_order': False, 'shape': (3,), }".to_vec();
    npy.extend_from_slice(&[0u8; 24]);
    let mut mat = b"MATLAB 5.0 MAT-file, Platform: GLNXA64, Created on: Tue Dec 15 2026".to_vec();
    mat.resize(128, b' ');
    mat.extend_from_slice(&[0, 1, 0x49, 0x4d, 14, 0, 0, 0]);
    let mut hdf5 = vec![0u8; 512];
    hdf5[..21].copy_from_slice(b"MATLAB 7.3 MAT-file, ");
    hdf5.extend_from_slice(b"\x89HDF\r\n\x1a\n");
    hdf5.extend_from_slice(&[0u8; 64]);
    let npz = b"PK\x03\x04\x14\x00\x00\x00\x00\x00u.npy".to_vec();
    let garbage: Vec<u8> = (0..600u32).map(|i| (i * 97 % 251) as u8).collect();
    for (bytes, what) in [(npy, "NumPy .npy"), (mat, "MATLAB .mat (v5)"), (hdf5, "HDF5"), (npz, "zip archive"), (garbage, "binary data")] {
        let err = parse(&bytes).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, Error::NotCsv { .. }), "{what}: {err:?}");
        assert!(msg.starts_with("data.x: this is ") && msg.contains(what) && msg.contains("not CSV text"), "{msg}");
        assert_eq!(msg.lines().count(), 1, "{msg}");
    }
}

/// A non-finite value read from a file names the file as well as the column
/// and line.
#[test]
fn non_finite_values_name_the_file() {
    let err = parse(b"u1,y1\n1,2\n3,NaN\n").unwrap_err();
    let msg = err.to_string();
    assert!(msg.starts_with("data.x: y1, sample 1 (line 3)") && msg.contains("not finite"), "{msg}");
}

/// Data whose Gram products would overflow f64 are refused before any
/// work, pointing to --scale; with scaling the same data identify.
#[test]
fn huge_values_point_to_scale() {
    use lpvsid::identify::{identify, Order};
    let exp = lpvsid::cases::Verdult::builtin().generate(400, Some(40.0), 2).unwrap();
    let big = |m: faer::MatRef<'_, f64>| faer::Scale(1e200) * m;
    let huge = Dataset::new(big(exp.train.u()), big(exp.train.y()), Some(exp.train.mu().to_owned())).unwrap();
    let opts = LpvParams::opt(2, 2).order(Order::Fixed(4));
    let err = identify(&huge, &opts).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, Error::DataTooLarge { max } if max > 1e200), "{err:?}");
    assert!(msg.starts_with("the data reach ") && msg.contains("`scale`"), "{msg}");
    identify(&huge, &opts.clone().scale(true)).unwrap();
}

/// A quoted field may hold a line break; an error quoting it stays on one
/// line (found by the property tests: `'0.34\n-' is not a number`).
#[test]
fn errors_quoting_a_field_with_a_line_break_stay_on_one_line() {
    let err = parse(b"u1,y1\n1,2\n\"3\n-\",4\n").unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, Error::NotANumber { .. }), "{err:?}");
    assert_eq!(msg, "data.x: line 3, column 'u1': '3\\n-' is not a number");
    let err = Dataset::parse_csv(
        &b"u1,y1\n1,2\n"[..],
        "data.x",
        &lpvsid::data::CsvColumns { outputs: Some(vec!["y\n9".into()]), ..Default::default() },
    )
    .unwrap_err();
    assert_eq!(err.to_string().lines().count(), 1, "{err}");
}
