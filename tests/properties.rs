//! Property tests of every parser and of the command line: random
//! mutations of valid CSV, model JSON, results JSON lines and CLI argument
//! lists never panic or hang, and each gives a result or a one-line error.
//! (Panics fail the test by themselves; "one line" is checked on every
//! error's message, and on the binary's stderr with exit code 2.)

use proptest::prelude::*;
use std::sync::OnceLock;

/// An edit of a text: byte position (taken modulo the length) and what to do.
#[derive(Clone, Debug)]
enum Edit {
    Delete(usize, usize),
    Insert(usize, &'static str),
    Replace(usize, u8),
    Truncate(usize),
    DuplicateLine(usize),
}

/// Fragments that parsers stumble on: delimiters, quotes, line ends,
/// numbers at the edge of f64, words where numbers go, UTF-8 and binary.
const FRAGMENTS: &[&str] = &[
    ",",
    ";",
    "\t",
    "\n",
    "\r\n",
    "\"",
    "-",
    "e",
    ".",
    "NaN",
    "inf",
    "-inf",
    "1e400",
    "1e-400",
    "0x10",
    "",
    " ",
    "y1",
    "u1",
    "mu1",
    "t",
    "µ",
    "\u{feff}",
    "\0",
    "{",
    "}",
    "[",
    "]",
    ":",
    "null",
    "true",
    "\"error\":",
    "1e308",
    "-0",
    "99999999999999999999999",
];

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), 1usize..8).prop_map(|(p, n)| Edit::Delete(p, n)),
        (any::<usize>(), proptest::sample::select(FRAGMENTS)).prop_map(|(p, f)| Edit::Insert(p, f)),
        (any::<usize>(), any::<u8>()).prop_map(|(p, b)| Edit::Replace(p, b)),
        any::<usize>().prop_map(Edit::Truncate),
        any::<usize>().prop_map(Edit::DuplicateLine),
    ]
}

/// Applies the edits to the bytes of `text` (the result need not be UTF-8).
fn mutate(text: &str, edits: &[Edit]) -> Vec<u8> {
    let mut b = text.as_bytes().to_vec();
    for e in edits {
        let at = |p: usize, len: usize| if len == 0 { 0 } else { p % (len + 1) };
        match *e {
            Edit::Delete(p, n) => {
                let i = at(p, b.len()).min(b.len());
                let j = (i + n).min(b.len());
                b.drain(i..j);
            }
            Edit::Insert(p, f) => {
                let i = at(p, b.len());
                b.splice(i..i, f.bytes());
            }
            Edit::Replace(p, v) => {
                if !b.is_empty() {
                    let i = p % b.len();
                    b[i] = v;
                }
            }
            Edit::Truncate(p) => b.truncate(at(p, b.len())),
            Edit::DuplicateLine(p) => {
                let lines: Vec<&[u8]> = b.split(|&c| c == b'\n').collect();
                let i = p % lines.len().max(1);
                let line = lines.get(i).map(|l| l.to_vec()).unwrap_or_default();
                let mut out = Vec::new();
                for (k, l) in lines.iter().enumerate() {
                    out.extend_from_slice(l);
                    out.push(b'\n');
                    if k == i {
                        out.extend_from_slice(&line);
                        out.push(b'\n');
                    }
                }
                out.pop();
                b = out;
            }
        }
    }
    b
}

fn one_line(e: &lpvsid::Error) -> Result<(), TestCaseError> {
    let msg = e.to_string();
    prop_assert!(!msg.contains('\n') && !msg.trim().is_empty(), "not one line: {msg:?}");
    Ok(())
}

/// 40 samples of Verdult's system as CSV (4 scheduling, 2 inputs, 3 outputs).
fn csv_text() -> &'static str {
    static T: OnceLock<String> = OnceLock::new();
    T.get_or_init(|| {
        let exp = lpvsid::cases::Verdult::builtin().generate(40, Some(40.0), 1).unwrap();
        let mut out = Vec::new();
        exp.train.write_csv_to(&mut out).unwrap();
        String::from_utf8(out).unwrap()
    })
}

fn model() -> &'static lpvsid::LpvModel {
    static M: OnceLock<lpvsid::LpvModel> = OnceLock::new();
    M.get_or_init(|| lpvsid::cases::Verdult::builtin().generate(40, None, 1).unwrap().truth)
}

/// Three results lines of a real study (one of them a failed run).
fn results_text() -> &'static str {
    static T: OnceLock<String> = OnceLock::new();
    T.get_or_init(|| {
        let case = lpvsid::study::Case::Verdult;
        let runs = lpvsid::study::run_study(case, 1, &[0, 1], 300, Some(40.0), &case.default_params()).unwrap();
        let mut s: String = runs.iter().map(|r| serde_json::to_string(r).unwrap() + "\n").collect();
        s += "{\"case\":\"verdult\",\"master_seed\":1,\"run_id\":2,\"error\":\"too few samples\"}\n";
        s
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn mutated_csv_reads_or_fails_in_one_line(edits in proptest::collection::vec(edit(), 1..6)) {
        let bytes = mutate(csv_text(), &edits);
        match lpvsid::Dataset::parse_csv(bytes.as_slice(), "mutated.csv", &Default::default()) {
            Ok(load) => {
                // What was read is usable: an identification of it returns.
                let opts = lpvsid::identify::LpvParams::opt(2, 2).order(lpvsid::identify::Order::Fixed(2));
                if let Err(e) = lpvsid::identify::identify(&load.data, &opts) { one_line(&e)?; }
            }
            Err(e) => one_line(&e)?,
        }
    }

    #[test]
    fn mutated_model_json_loads_or_fails_in_one_line(edits in proptest::collection::vec(edit(), 1..6)) {
        let bytes = mutate(&model().to_json(), &edits);
        let text = String::from_utf8_lossy(&bytes);
        match lpvsid::LpvModel::from_json(&text) {
            Ok(m) => {
                // A model that loads simulates, or says why not.
                let u = faer::Mat::from_fn(m.inputs(), 20, |i, k| ((i + k) as f64).sin());
                let mu = faer::Mat::from_fn(m.scheduling(), 20, |i, _| if i == 0 { 1.0 } else { 0.1 });
                let data = lpvsid::Dataset::new(u, faer::Mat::zeros(m.outputs(), 20), if m.scheduling() > 1 { Some(mu) } else { None });
                if let Ok(data) = data {
                    if let Err(e) = m.simulate(&data, None) { one_line(&e)?; }
                    if let Err(e) = lpvsid::validate::validate(&m, &data, lpvsid::validate::Loop::Open) { one_line(&e)?; }
                }
            }
            Err(e) => one_line(&e)?,
        }
    }

    #[test]
    fn mutated_results_read_or_fail_in_one_line(edits in proptest::collection::vec(edit(), 1..6)) {
        let bytes = mutate(results_text(), &edits);
        let scratch = tempfile::tempdir().unwrap();
        let path = scratch.path().join("results.jsonl");
        std::fs::write(&path, &bytes).unwrap();
        match lpvsid::study::read_results(std::slice::from_ref(&path)) {
            Ok(r) => {
                for w in &r.warnings { prop_assert!(!w.contains('\n')); }
                if let Err(e) = lpvsid::study::summarize_results(&r) { one_line(&e)?; }
                if let Err(e) = r.check_unique() { one_line(&e)?; }
            }
            Err(e) => one_line(&e)?,
        }
    }
}

/// Files the CLI cases point at, made once.
fn fixtures() -> &'static (std::path::PathBuf, Vec<String>) {
    static F: OnceLock<(std::path::PathBuf, Vec<String>)> = OnceLock::new();
    F.get_or_init(|| {
        // Made once for the whole run (a static is never dropped), so in
        // cargo's per-target scratch directory rather than /tmp.
        let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("properties-cli");
        std::fs::create_dir_all(&dir).unwrap();
        let exp = lpvsid::cases::Verdult::builtin().generate(200, Some(40.0), 3).unwrap();
        exp.train.write_csv(&dir.join("data.csv")).unwrap();
        exp.truth.save(&dir.join("model.json")).unwrap();
        std::fs::write(dir.join("results.jsonl"), results_text()).unwrap();
        std::fs::write(dir.join("garbage.csv"), b"\x93NUMPY\x01\x00garbage").unwrap();
        let p = |n: &str| dir.join(n).display().to_string();
        let values = vec![
            p("data.csv"),
            p("model.json"),
            p("results.jsonl"),
            p("garbage.csv"),
            p("missing.csv"),
            p("out/x.json"),
            p("o.json"),
            p("o.csv"),
            p("o.svg"),
            p("o.jsonl"),
            p("gen"),
        ];
        (dir, values)
    })
}

const WORDS: &[&str] = &[
    "identify",
    "validate",
    "simulate",
    "generate",
    "summarize",
    "plot",
    "cases",
    "montecarlo",
    "--data",
    "--model",
    "--out",
    "--method",
    "lpv-pbsid-opt",
    "lpv-pbsid",
    "lti-pbsid-opt",
    "periodic-pbsid",
    "bogus",
    "--past",
    "--future",
    "--order",
    "0",
    "1",
    "2",
    "3",
    "-1",
    "-40",
    "1e9",
    "abc",
    "--samples",
    "5",
    "50",
    "300",
    "--runs",
    "--case",
    "verdult",
    "bilinear",
    "nope",
    "--snr",
    "inf",
    "--seed",
    "--reg",
    "tikhonov:gcv",
    "tsvd:gcv",
    "tikhonov:-1",
    "--form",
    "kernel",
    "primal",
    "--scale",
    "--select",
    "--memory-limit-gib",
    "--period",
    "10",
    "--mu",
    "1,0,0,0",
    "--inputs",
    "u1,u2",
    "--outputs",
    "y9",
    "--scheduling",
    "",
    "--bilinear",
    "--structure",
    "B=pv",
    "histogram",
    "eigenvalues",
    "bode",
    "singular-values",
    "--backend",
    "cpu",
    "--resume",
    "--fail-fast",
    "--json",
    "--score-anyway",
    "--closed-loop",
    "--reference",
    "--shard",
    "1/2",
    "3/2",
    "--help",
    "--low-rank",
    "off",
];

fn arg() -> impl Strategy<Value = String> {
    let n_files = fixtures().1.len();
    prop_oneof![
        3 => proptest::sample::select(WORDS).prop_map(String::from),
        1 => (0..n_files).prop_map(|i| fixtures().1[i].clone()),
    ]
}

/// A valid command line per subcommand; the cases mutate these, so that
/// they reach past the argument parser into the commands themselves.
const BASES: &[&[&str]] = &[
    &["identify", "--data", "data.csv", "--method", "lpv-pbsid-opt", "--past", "2", "--future", "2", "--order", "4", "--out", "o.json"],
    &["validate", "--model", "model.json", "--data", "data.csv"],
    &["simulate", "--model", "model.json", "--data", "data.csv", "--out", "o.csv"],
    &["generate", "--case", "verdult", "--samples", "300", "--out", "gen"],
    &["summarize", "results.jsonl"],
    &["plot", "histogram", "results.jsonl", "--out", "o.svg"],
    &["montecarlo", "--case", "verdult", "--runs", "2", "--samples", "300", "--out", "o.jsonl"],
    &["cases"],
];

/// An edit of an argument list: remove, replace or insert at a position.
#[derive(Clone, Debug)]
enum ArgEdit {
    Remove(usize),
    Replace(usize, String),
    Insert(usize, String),
}

fn arg_edit() -> impl Strategy<Value = ArgEdit> {
    prop_oneof![
        any::<usize>().prop_map(ArgEdit::Remove),
        (any::<usize>(), arg()).prop_map(|(i, a)| ArgEdit::Replace(i, a)),
        (any::<usize>(), arg()).prop_map(|(i, a)| ArgEdit::Insert(i, a)),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, failure_persistence: None, ..ProptestConfig::default() })]

    /// The binary never panics or hangs (60 s per call): exit 0, or exit 2
    /// with one stderr line starting "lpvsid: " (besides note/warning lines).
    #[test]
    fn random_command_lines_exit_cleanly(base in 0..BASES.len(), edits in proptest::collection::vec(arg_edit(), 0..4)) {
        use std::io::Read;
        let mut args: Vec<String> = BASES[base].iter().map(|s| s.to_string()).collect();
        for e in &edits {
            match e {
                ArgEdit::Remove(i) if !args.is_empty() => { let i = i % args.len(); args.remove(i); }
                ArgEdit::Replace(i, a) if !args.is_empty() => { let i = i % args.len(); args[i] = a.clone(); }
                ArgEdit::Insert(i, a) => { let i = i % (args.len() + 1); args.insert(i, a.clone()); }
                _ => {}
            }
        }
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_lpvsid"))
            .args(&args).current_dir(&fixtures().0)
            .stdout(std::process::Stdio::null()).stderr(std::process::Stdio::piped()).spawn().unwrap();
        let mut stderr = child.stderr.take().unwrap();
        let reader = std::thread::spawn(move || { let mut s = String::new(); let _ = stderr.read_to_string(&mut s); s });
        let t0 = std::time::Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() { break s; }
            if t0.elapsed().as_secs() > 60 { let _ = child.kill(); prop_assert!(false, "hang: lpvsid {args:?}"); }
            std::thread::sleep(std::time::Duration::from_millis(1));
        };
        let err = reader.join().unwrap();
        match status.code() {
            Some(0) => {}
            // No command at all: the top-level help, as every CLI does.
            Some(2) if err.contains("\nUsage: lpvsid <COMMAND>\n") && !args.iter().any(|a| BASES.iter().any(|b| b[0] == a)) => {}
            Some(2) => {
                let lines: Vec<&str> = err.lines().filter(|l| !l.starts_with("note: ") && !l.starts_with("warning: ")).collect();
                prop_assert!(lines.len() == 1 && lines[0].starts_with("lpvsid: "), "lpvsid {args:?}: stderr {err:?}");
            }
            other => prop_assert!(false, "lpvsid {args:?}: exit {other:?}, stderr {err:?}"),
        }
    }
}
