//! Every bad input listed in the data specification gets its own error
//! variant naming the row, column or option.

mod common;

use common::temp_file;
use lpvsid::data::CsvColumns;
use lpvsid::identify::{identify, Method, Order};
use lpvsid::identify::{LpvParams, LtiParams};
use lpvsid::{Dataset, Error};

fn parse(text: &str, cols: &CsvColumns) -> lpvsid::Result<Dataset> {
    Dataset::parse_csv(text.as_bytes(), "train.csv", cols).map(|l| l.data)
}

#[test]
fn non_finite_value_names_column_and_line() {
    let err = parse("u1,y1\n1,2\n3,NaN\n", &CsvColumns::default()).unwrap_err();
    match &err {
        Error::NonFinite { field, sample, line, .. } => assert_eq!((field.as_str(), *sample, *line), ("y1", 1, Some(3))),
        other => panic!("wrong error {other:?}"),
    }
    assert!(err.to_string().contains("y1") && err.to_string().contains("line 3"), "{err}");
    let err = parse("u1,y1\n1,inf\n", &CsvColumns::default()).unwrap_err();
    assert!(matches!(err, Error::NonFinite { .. }), "{err:?}");
    // From slices too.
    let err = Dataset::from_rows(&[vec![1.0, f64::INFINITY]], &[vec![0.0, 0.0]], &[]).unwrap_err();
    assert!(matches!(err, Error::NonFinite { sample: 1, .. }), "{err:?}");
}

#[test]
fn not_a_number_names_the_text() {
    let err = parse("u1,y1\n1,2\n3,abc\n", &CsvColumns::default()).unwrap_err();
    assert!(matches!(&err, Error::NotANumber { line: 3, column, value, .. } if column == "y1" && value == "abc"), "{err:?}");
}

#[test]
fn ragged_row_names_the_line() {
    let err = parse("u1,y1\n1,2\n3\n4,5\n", &CsvColumns::default()).unwrap_err();
    assert!(matches!(err, Error::RaggedRow { line: 3, expected: 2, found: 1, .. }), "{err:?}");
}

#[test]
fn missing_and_duplicate_columns() {
    let cols = CsvColumns { inputs: Some(vec!["u9".into()]), ..Default::default() };
    let err = parse("u1,y1\n1,2\n", &cols).unwrap_err();
    assert!(matches!(&err, Error::MissingColumn { name, option, .. } if name == "u9" && option == "`inputs`"), "{err:?}");
    assert!(err.to_string().contains("u1, y1"), "the error lists what is there: {err}");

    let err = parse("u1,y1,u1\n1,2,3\n", &CsvColumns::default()).unwrap_err();
    assert!(matches!(&err, Error::DuplicateColumn { name, .. } if name == "u1"), "{err:?}");

    let cols = CsvColumns { inputs: Some(vec!["u1".into(), "u1".into()]), ..Default::default() };
    let err = parse("u1,y1\n1,2\n", &cols).unwrap_err();
    assert!(matches!(&err, Error::DuplicateColumn { place, .. } if place == "`inputs`"), "{err:?}");

    let cols = CsvColumns { inputs: Some(vec!["y1".into()]), ..Default::default() };
    let err = parse("u1,y1\n1,2\n", &cols).unwrap_err();
    assert!(matches!(&err, Error::DuplicateColumn { place, .. } if place.contains("`inputs`") && place.contains("`outputs`")), "{err:?}");

    let err = parse("u1,u2\n1,2\n", &CsvColumns::default()).unwrap_err();
    assert!(matches!(err, Error::NoOutputs), "{err:?}");
}

#[test]
fn default_columns_in_numeric_order_and_others_ignored() {
    let load = Dataset::parse_csv("y2,u10,label,u2,y1,mu1,t\n1,2,a,3,4,1,0\n5,6,b,7,8,1,0.5\n".as_bytes(), "x.csv", &CsvColumns::default())
        .unwrap();
    let d = &load.data;
    assert_eq!(d.input_names(), ["u2", "u10"]);
    assert_eq!(d.output_names(), ["y1", "y2"]);
    assert_eq!(d.scheduling_names(), ["mu1"]);
    assert_eq!(load.ignored, ["label"]);
    assert_eq!((d.u()[(0, 1)], d.u()[(1, 1)], d.y()[(0, 0)], d.y()[(1, 0)]), (7.0, 6.0, 4.0, 1.0));
    assert_eq!(d.sample_time(), Some(0.5));
    let err = Dataset::parse_csv("t,u1,y1\n0,1,2\n1,1,2\n3,1,2\n".as_bytes(), "x.csv", &CsvColumns::default()).unwrap_err();
    assert!(matches!(err, Error::NonUniformTime { line: 4, .. }), "{err:?}");
}

#[test]
fn csv_write_read_is_bit_identical() {
    let exp = lpvsid::cases::ClosedLoopLti::builtin().generate(200, Some(20.0), 3).unwrap();
    let path = temp_file("round.csv", "");
    exp.train.write_csv(&path).unwrap();
    let back = Dataset::read_csv(&path, &CsvColumns::default()).unwrap().data;
    assert_eq!(back.u(), exp.train.u());
    assert_eq!(back.y(), exp.train.y());
}

#[test]
fn too_few_samples_states_the_minimum() {
    let exp = lpvsid::cases::ClosedLoopLti::builtin().generate(40, None, 1).unwrap();
    let err = identify(&exp.train, &LtiParams::opt(10, 10)).unwrap_err();
    // The ARX regression has p(r+l) + r = 42 regressors: N ≥ 42 + p + f − 1 = 61.
    match &err {
        Error::TooFewSamples { samples: 40, past: 10, future: 10, minimum, .. } => assert_eq!(*minimum, 61),
        other => panic!("wrong error {other:?}"),
    }
    assert!(err.to_string().contains("at least 61"), "{err}");
    // Exactly the minimum works.
    let exp = lpvsid::cases::ClosedLoopLti::builtin().generate(61, Some(20.0), 1).unwrap();
    let mut o = LtiParams::opt(10, 10);
    o.windows.order = Order::Fixed(2);
    identify(&exp.train, &o).unwrap();
}

#[test]
fn scheduling_not_affine_and_rank_deficient() {
    let ones = vec![1.0; 6];
    let d = Dataset::from_rows(&[vec![0.0; 6]], &[vec![0.0; 6]], &[vec![1.0, 1.0, 0.5, 1.0, 1.0, 1.0], vec![0.1; 6]]).unwrap();
    assert!(matches!(d.check_affine(), Err(Error::SchedulingNotAffine { sample: 2, value, .. }) if value == 0.5));
    let rho = vec![0.3, -0.2, 0.5, 0.1, 0.9, -0.4];
    let twice: Vec<f64> = rho.iter().map(|v| 2.0 * v).collect();
    let d = Dataset::from_rows(&[vec![0.0; 6]], &[vec![0.0; 6]], &[ones.clone(), rho.clone(), twice]).unwrap();
    d.check_affine().unwrap();
    assert!(matches!(d.check_scheduling_rank(0, 5), Err(Error::SchedulingRankDeficient { rank: 2, m: 3, .. })));
    let d = Dataset::from_rows(&[vec![0.0; 6]], &[vec![0.0; 6]], &[ones, rho]).unwrap();
    d.check_scheduling_rank(0, 5).unwrap();
    // Constant over the range checked: rank 1 < 2.
    assert!(matches!(d.check_scheduling_rank(2, 2), Err(Error::SchedulingRankDeficient { rank: 1, m: 2, .. })));
}

#[test]
fn unknown_method_order_too_large_and_bad_windows() {
    let err = "lti-n4sid".parse::<Method>().unwrap_err();
    assert!(matches!(&err, Error::UnknownMethod { name, .. } if name == "lti-n4sid"));
    assert!(err.to_string().contains("lti-pbsid-opt"), "lists the valid names: {err}");

    let exp = lpvsid::cases::ClosedLoopLti::builtin().generate(500, Some(20.0), 1).unwrap();
    let mut o = LtiParams::pbsid(5, 3);
    o.windows.order = Order::Fixed(7);
    assert!(matches!(identify(&exp.train, &o), Err(Error::OrderTooLarge { order: 7, max: 6, .. })));
    o.windows.order = Order::Fixed(0);
    assert!(matches!(identify(&exp.train, &o), Err(Error::InvalidParameter { .. })));
    let o = LtiParams::opt(4, 6);
    assert!(matches!(identify(&exp.train, &o), Err(Error::InvalidParameter { param, .. }) if param == "future"));
    let o = LtiParams::pbsid(0, 3);
    assert!(matches!(identify(&exp.train, &o), Err(Error::InvalidParameter { param, .. }) if param == "past"));
}

#[test]
fn inputs_are_not_modified() {
    let exp = lpvsid::cases::ClosedLoopLti::builtin().generate(800, Some(20.0), 2).unwrap();
    let before = exp.train.clone();
    let _ = identify(&exp.train, &LtiParams::pbsid(6, 6)).unwrap();
    assert_eq!(before.u(), exp.train.u());
    assert_eq!(before.y(), exp.train.y());
}

mod lpv {
    use lpvsid::cases::Verdult;
    use lpvsid::identify::{identify, Form, LpvParams, Method, Order, Params, Setting};
    use lpvsid::model::Structure;
    use lpvsid::solve::Regularisation;
    use lpvsid::{Dataset, Error};

    fn verdult(n: usize) -> Dataset {
        Verdult::builtin().generate(n, Some(40.0), 5).unwrap().train
    }

    #[test]
    fn windows_too_large_for_n() {
        let err = identify(&verdult(30), &LpvParams::opt(12, 12)).unwrap_err();
        // Γ·K·Z0 has f·l = 36 rows: Ñ ≥ 37, N ≥ 37 + p + f − 1 = 60.
        assert!(matches!(err, Error::TooFewSamples { samples: 30, minimum: 60, .. }), "{err:?}");
    }

    #[test]
    fn primal_memory_blow_up_is_refused_before_work() {
        let o = LpvParams::opt(8, 8).form(Form::Primal);
        let err = identify(&verdult(1000), &o).unwrap_err();
        assert!(matches!(&err, Error::TooBig { .. }), "{err:?}");
        let msg = err.to_string();
        assert!(msg.contains("`form = kernel`") && msg.contains("GiB"), "{msg}");
        // q = (r + l)·Σ_{j=1..8} 4^j + r = 5·87 380 + 2 regressor rows.
        assert!(msg.contains("436902"), "{msg}");
    }

    #[test]
    fn kernel_memory_is_estimated_first() {
        let o = LpvParams::opt(3, 3).memory_limit(1 << 20);
        let err = identify(&verdult(1000), &o).unwrap_err();
        assert!(matches!(err, Error::TooBig { limit: 1048576, .. }), "{err:?}");
    }

    #[test]
    fn order_larger_than_f_times_l() {
        let o = LpvParams::pbsid(3, 3).order(Order::Fixed(10));
        assert!(matches!(identify(&verdult(400), &o), Err(Error::OrderTooLarge { order: 10, max: 9, .. })));
    }

    #[test]
    fn scheduling_checks_run_before_lpv_work() {
        let d = verdult(300);
        let mut mu = d.mu().to_owned();
        mu[(0, 17)] = 0.9;
        let bad = d.with_scheduling(mu).unwrap();
        let err = identify(&bad, &LpvParams::opt(3, 3)).unwrap_err();
        assert!(matches!(err, Error::SchedulingNotAffine { sample: 17, .. }), "{err:?}");
        let mut mu = d.mu().to_owned();
        for k in 0..mu.ncols() {
            mu[(3, k)] = 2.0 * mu[(1, k)];
        }
        let dependent = d.with_scheduling(mu).unwrap();
        let err = identify(&dependent, &LpvParams::opt(3, 3)).unwrap_err();
        assert!(matches!(err, Error::SchedulingRankDeficient { rank: 3, m: 4, .. }), "{err:?}");
    }

    #[test]
    fn structures_outside_the_table_and_lti_misuse() {
        let s = Structure::parse("C=pv", Structure::CHAPTER4).unwrap();
        let o = LpvParams::opt(3, 3).structure(s);
        assert!(matches!(identify(&verdult(400), &o), Err(Error::UnsupportedStructure { .. })));
        // An LTI method's parameters have no regularisation; set by name, it is refused.
        let err = Params::new(Method::LtiPbsidOpt, 3, 3).set(Setting::Regularisation(Regularisation::TIKHONOV_GCV)).unwrap_err();
        assert!(matches!(&err, Error::InvalidParameter { param, .. } if param == "regularisation"), "{err:?}");
        let o = LpvParams::opt(3, 3).regularisation(Regularisation::tsvd(5000));
        assert!(matches!(identify(&verdult(400), &o), Err(Error::InvalidParameter { .. })));
    }
}

/// Library errors name parameters as fields, never command-line flags: a
/// bad window reads "past window p = 0: must be ≥ 1"; the CLI prints the
/// flag for the same error.
#[test]
fn library_errors_name_fields_and_the_cli_names_flags() {
    let exp = lpvsid::cases::Verdult::builtin().generate(300, None, 1).unwrap();
    let err = identify(&exp.train, &LpvParams::opt(0, 3)).unwrap_err();
    assert!(matches!(&err, Error::InvalidParameter { param, .. } if param == "past"), "{err:?}");
    assert_eq!(err.to_string(), "invalid `past`: past window p = 0: must be ≥ 1");
    let o = LpvParams::opt(3, 3).order(Order::Fixed(40));
    let msg = identify(&exp.train, &o).unwrap_err().to_string();
    assert!(msg.ends_with("raise `future` or lower `order`") && !msg.contains("--"), "{msg}");
    let csv = common::temp_file("errors-fields.csv", "");
    exp.train.write_csv(&csv).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lpvsid"))
        .args([
            "identify",
            "--data",
            csv.to_str().unwrap(),
            "--method",
            "lpv-pbsid-opt",
            "--past",
            "0",
            "--future",
            "3",
            "--out",
            "/tmp/x.json",
        ])
        .output()
        .unwrap();
    assert_eq!(String::from_utf8_lossy(&out.stderr).trim(), "lpvsid: invalid --past: past window p = 0: must be ≥ 1");
}

/// A period longer than the data (the §3.8.2 system, 18 000 samples, asked
/// for a period of 100 000) is said to be that, with the longest period that
/// fits, before the planner prices phases that could never be filled.
#[test]
fn a_period_longer_than_the_data_is_named() {
    use lpvsid::cases::{Mimo3, Mimo3Scheduling};
    use lpvsid::identify::{PeriodicParams, Variant};
    let exp = Mimo3::builtin().generate_with(Mimo3Scheduling::Mu2, 18000, Some(30.0), 1).unwrap();
    let long = PeriodicParams::new(Variant::Opt, 7, 7).order(Order::Fixed(3)).period(100_000);
    let err = identify(&exp.train, &long).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, Error::TooFewSamples { samples: 18000, .. }), "{err:?}");
    // Each phase needs more window starts than its q = p·(r + l) + r = 7·3 + 1
    // = 22 regressors: 23 periods, so (18000 + 1 − 14) / 23 = 782 samples per
    // period at most.
    assert!(text.contains("the period 100000 is longer than the data") && text.contains("a period of at most 782 fits"), "{text}");
    assert!(!text.contains("TiB"), "{text}");
    // A period that fits the data but not the phases' regressions: the same bound, without "longer than the data".
    let err = identify(&exp.train, &long.clone().period(9000)).unwrap_err().to_string();
    assert!(err.contains("at least 23 periods of 9000") && !err.contains("longer than the data"), "{err}");
}

/// An input that never moves identifies (the other inputs still carry
/// information) with a warning naming it and what cannot be identified.
#[test]
fn an_input_that_never_moves_is_warned_about() {
    let exp = lpvsid::cases::Verdult::builtin().generate(600, Some(40.0), 2).unwrap();
    let t = &exp.train;
    for (value, how) in [(0.0, "input u2 is identically zero"), (1.5, "input u2 is constant (1.5)")] {
        let u = faer::Mat::from_fn(2, t.samples(), |i, k| if i == 1 { value } else { t.u()[(i, k)] });
        let data = Dataset::new(u, t.y().to_owned(), Some(t.mu().to_owned())).unwrap();
        let id = identify(&data, &LpvParams::opt(3, 3).order(Order::Fixed(4))).unwrap();
        let w = id.warnings.iter().find(|w| w.starts_with(how)).unwrap_or_else(|| panic!("no warning {how}: {:?}", id.warnings));
        assert!(w.contains("the columns of B and D that multiply it cannot be identified"), "{w}");
    }
    let id = identify(t, &LpvParams::opt(3, 3).order(Order::Fixed(4))).unwrap();
    assert!(id.warnings.iter().all(|w| !w.starts_with("input ")), "{:?}", id.warnings);
}

/// GCV's level at an end of its grid is a warning naming the numbers. At
/// the top (§4.8.1 at 40 dB with p = 40: products of 40 scheduling values
/// make the kernel's eigenvalues ~10¹⁸ and GCV shrinks the predictor to
/// nothing) the model validates at 0 %, which is why it is warned about;
/// at the bottom (noise-free data, p = 5) the regression is in effect
/// unregularised. An interior λ (p = 3, 40 dB) gives neither.
#[test]
fn gcv_at_an_end_of_its_grid_is_warned_about() {
    use lpvsid::solve::Regularisation;
    let gcv = |p: usize| LpvParams::opt(p, p).order(Order::Fixed(4)).regularisation(Regularisation::TIKHONOV_GCV);
    let grid = |w: &[String]| w.iter().filter(|w| w.starts_with("GCV chose")).cloned().collect::<Vec<_>>();
    let exp = lpvsid::cases::Verdult::builtin().generate(1000, Some(40.0), 4).unwrap();
    let id = identify(&exp.train, &gcv(40)).unwrap();
    let top = grid(&id.warnings);
    assert_eq!(top.len(), 1, "{:?}", id.warnings);
    assert!(
        top[0].starts_with("GCV chose λ at the top of its grid in 1 of 1 regressions (λ = ") && top[0].contains("shrunk to nearly nothing"),
        "{}",
        top[0]
    );
    let vaf = lpvsid::validate::validate(&id.model, &exp.validation, lpvsid::validate::Loop::Open).map(|v| v.vaf).unwrap_or(vec![0.0; 3]);
    assert!(vaf.iter().all(|&v| v < 1.0), "a warned model that validates: {vaf:?}");
    assert!(grid(&identify(&exp.train, &gcv(3)).unwrap().warnings).is_empty());
    let clean = lpvsid::cases::Verdult::builtin().generate(1000, None, 4).unwrap();
    let bottom = grid(&identify(&clean.train, &gcv(5)).unwrap().warnings);
    assert!(bottom.len() == 1 && bottom[0].starts_with("GCV chose λ at the bottom of its grid in 1 of 1 regressions"), "{bottom:?}");
}

/// Bilinear identification schedules on the inputs themselves, so their
/// mean cannot be removed: `offsets = estimate` is refused naming both.
#[test]
fn offsets_are_refused_for_bilinear_identification() {
    let exp = lpvsid::cases::Bilinear::builtin().generate(400, None, 1).unwrap();
    let mut o = LpvParams::opt(3, 2).order(Order::Fixed(2));
    o.bilinear = true;
    o.common.offsets = lpvsid::identify::OffsetMode::Estimate;
    let err = identify(&exp.train, &o).unwrap_err().to_string();
    assert!(err.contains("`offsets`") && err.contains("bilinear identification schedules on the inputs"), "{err}");
}

/// bpdn is solved on the primal form's Gram: asking for a kernel route is
/// refused in one line; cv is bpdn's rule only, and bpdn takes no GCV.
#[test]
fn bpdn_on_a_kernel_route_is_refused() {
    use lpvsid::identify::{Form, LowRank};
    use lpvsid::solve::Regularisation;
    let exp = lpvsid::cases::Verdult::builtin().generate(300, Some(40.0), 1).unwrap();
    let mut o = LpvParams::opt(2, 2).order(Order::Fixed(4)).regularisation(Regularisation::BPDN_CV);
    o.form = Form::Kernel;
    let err = identify(&exp.train, &o).unwrap_err().to_string();
    assert!(
        err.contains("`regularisation`")
            && err.contains("bpdn (sparse coefficients) is solved on the primal form's Gram, which form = kernel does not build"),
        "{err}"
    );
    o.form = Form::Auto;
    o.low_rank = LowRank::Always;
    assert!(identify(&exp.train, &o).unwrap_err().to_string().contains("which low_rank = always does not build"));
    for (text, needle) in [
        ("tikhonov:cv", "λ must be a positive number"),
        ("bpdn:gcv", "λ must be a positive number"),
        ("bpdn:-1", "λ must be a positive number"),
    ] {
        let err = text.parse::<Regularisation>().unwrap_err().to_string();
        assert!(err.contains(needle), "{text}: {err}");
    }
}
