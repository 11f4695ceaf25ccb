//! Monte-Carlo studies: each run's stream depends only on (master seed, run
//! id), so sharded studies reproduce the unsharded one exactly.

use lpvsid::study::{run_study, shard_ids, summarize, Case, RunResult};

fn strip(mut r: RunResult) -> RunResult {
    r.seconds = lpvsid::study::StageSeconds { generate: 0.0, identify: 0.0, validate: 0.0 };
    r
}

#[test]
fn sharded_study_equals_one_shard() {
    let case = Case::Verdult;
    let opts = case.default_params();
    let all: Vec<RunResult> =
        run_study(case, 42, &shard_ids(6, 0, 1).unwrap(), 600, Some(40.0), &opts).unwrap().into_iter().map(strip).collect();
    let mut merged: Vec<RunResult> = Vec::new();
    for k in 0..3 {
        let ids = shard_ids(6, k, 3).unwrap();
        assert_eq!(ids.len(), 2);
        merged.extend(run_study(case, 42, &ids, 600, Some(40.0), &opts).unwrap().into_iter().map(strip));
    }
    merged.sort_by_key(|r| r.run_id);
    assert_eq!(all, merged, "VAF, eigenvalues and λ of every run are bit-identical");
    // Different runs do differ, and a different master seed changes them.
    assert_ne!(all[0].vaf, all[1].vaf);
    let other = strip(run_study(case, 43, &[0], 600, Some(40.0), &opts).unwrap().remove(0));
    assert_ne!(other.vaf, all[0].vaf);
    let s = summarize(&merged).unwrap();
    assert_eq!(s.runs, 6);
    assert!(s.mean.iter().all(|&v| v > 99.0), "{s:?}");
    let mut twice = merged.clone();
    twice.push(merged[0].clone());
    assert!(summarize(&twice).is_err(), "a shard merged twice is refused");
    assert!(shard_ids(6, 3, 3).is_err());
    assert!("wind".parse::<Case>().is_err());
}

/// The CLI study is bit-identical on 1 and 2 threads (each run's linear
/// algebra runs on its own thread), and sharded over processes: the
/// merged shard files hold the same lines, apart from the timings.
#[test]
fn cli_study_is_identical_on_any_thread_count_and_sharding() {
    let scratch = tmp("threads");
    let dir = scratch.path();
    let run = |threads: &str, shard: Option<&str>, name: &str| -> Vec<RunResult> {
        let out = dir.join(name);
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_lpvsid"));
        cmd.env("RAYON_NUM_THREADS", threads).args([
            "montecarlo",
            "--case",
            "verdult",
            "--runs",
            "6",
            "--samples",
            "600",
            "--seed",
            "9",
            "--out",
            out.to_str().unwrap(),
        ]);
        if let Some(s) = shard {
            cmd.args(["--shard", s]);
        }
        let o = cmd.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        lpvsid::study::read_results(&[out]).unwrap().runs.into_iter().map(strip).collect()
    };
    let one = run("1", None, "t1.jsonl");
    let two = run("2", None, "t2.jsonl");
    assert_eq!(one.len(), 6);
    // Written as the runs finish, but in run order.
    assert_eq!(two.iter().map(|r| r.run_id).collect::<Vec<_>>(), (0..6).collect::<Vec<_>>());
    assert_eq!(one, two, "1 vs 2 threads");
    let mut sharded = run("2", Some("0/2"), "s0.jsonl");
    sharded.extend(run("1", Some("1/2"), "s1.jsonl"));
    sharded.sort_by_key(|r| r.run_id);
    assert_eq!(one, sharded, "one process vs two shards");
}

/// The timings are the one part of a results line that differs between two
/// runs of the same study: blank them, keep every other byte.
fn without_timings(text: &str) -> String {
    text.lines()
        .map(|l| match (l.find("\"seconds\":{"), l.find("\"seconds\":{").and_then(|i| l[i..].find('}').map(|j| i + j))) {
            (Some(i), Some(j)) => format!("{}{}", &l[..i], &l[j + 1..]),
            _ => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// A fresh scratch directory, removed when the guard drops.
fn tmp(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new().prefix(&format!("lpvsid-study-{name}-")).tempdir().unwrap()
}

/// A failed run is recorded as one error line and the study goes on; with
/// fail-fast it stops, keeping the finished runs before it in the partial
/// file, which a resumed study completes.
#[test]
fn a_failed_run_is_recorded_and_the_study_goes_on() {
    use lpvsid::study::{read_results, run_one, summarize_results, write_study, StudyFile, StudyId};
    let scratch = tmp("inject");
    let dir = scratch.path();
    let case = Case::Verdult;
    let opts = case.default_params();
    let ids: Vec<u64> = (0..100).collect();
    let run = |id: u64| {
        if id == 40 {
            Err(lpvsid::Error::Numerical("injected failure".into()))
        } else {
            run_one(case, 5, id, 500, 1, Some(40.0), &opts)
        }
    };
    let out = dir.join("runs.jsonl");
    let study = StudyId { case: case.name(), master_seed: 5 };
    let report = write_study(&out, study, &ids, StudyFile::default(), &run, &|| {}).unwrap();
    assert_eq!((report.finished, report.failed.len(), report.kept), (99, 1, 0));
    let text = std::fs::read_to_string(&out).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 100);
    assert!(
        lines[40].contains("\"run_id\":40") && lines[40].contains("\"error\":\"numerical failure in injected failure\""),
        "{}",
        lines[40]
    );
    assert!(!lpvsid::study::partial_path(&out).exists(), "the partial file is renamed when complete");
    let r = read_results(std::slice::from_ref(&out)).unwrap();
    assert_eq!((r.runs.len(), r.failed.len()), (99, 1));
    assert_eq!(r.runs.iter().map(|x| x.run_id).collect::<Vec<_>>(), ids.iter().copied().filter(|&i| i != 40).collect::<Vec<_>>());
    let s = summarize_results(&r).unwrap();
    assert_eq!((s.runs, s.failed.clone()), (99, vec![40]));
    assert_eq!(r.failure_note().unwrap(), "1 run failed and is not counted: run 40 (numerical failure in injected failure)");

    // Fail-fast: the error names the run and the partial file; only the
    // in-order prefix before run 40 is written.
    let ff = dir.join("ff.jsonl");
    let e = write_study(&ff, study, &ids, StudyFile { fail_fast: true, resume: false }, &run, &|| {}).unwrap_err();
    let msg = e.to_string();
    let part = lpvsid::study::partial_path(&ff);
    assert!(msg.starts_with("run 40 failed: numerical failure in injected failure; the 40 runs finished before it are kept in "), "{msg}");
    assert!(!ff.exists() && part.exists());
    assert_eq!(std::fs::read_to_string(&part).unwrap().lines().count(), 40);
    // Resuming (with the failure gone) completes the same study.
    let fixed = |id: u64| run_one(case, 5, id, 500, 1, Some(40.0), &opts);
    let report = write_study(&ff, study, &ids, StudyFile { fail_fast: false, resume: true }, &fixed, &|| {}).unwrap();
    assert_eq!((report.kept, report.finished), (40, 60));
    let whole = write_study(&dir.join("whole.jsonl"), study, &ids, StudyFile::default(), &fixed, &|| {}).unwrap();
    assert_eq!(whole.finished, 100);
    assert_eq!(
        without_timings(&std::fs::read_to_string(&ff).unwrap()),
        without_timings(&std::fs::read_to_string(dir.join("whole.jsonl")).unwrap())
    );
    // A resumed file of another study is refused.
    let other = StudyId { case: case.name(), master_seed: 6 };
    let e = write_study(&ff, other, &ids, StudyFile { fail_fast: false, resume: true }, &fixed, &|| {}).unwrap_err().to_string();
    assert!(e.contains("holds runs of case verdult, master seed 5; this study is case verdult, master seed 6"), "{e}");
}

fn lpvsid_cmd() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_lpvsid"))
}

/// A study killed midway and resumed gives the uninterrupted study's file
/// (every byte but the timings); a cut last line is skipped with a warning
/// by summarize and by --resume, a cut line elsewhere is an error.
#[test]
fn a_killed_study_resumes_to_the_uninterrupted_file() {
    let scratch = tmp("resume");
    let dir = scratch.path();
    let args = |out: &std::path::Path| -> Vec<String> {
        ["montecarlo", "--case", "verdult", "--runs", "60", "--samples", "800", "--seed", "3", "--out", out.to_str().unwrap()]
            .map(String::from)
            .to_vec()
    };
    let whole = dir.join("whole.jsonl");
    let o = lpvsid_cmd().args(args(&whole)).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let expected = without_timings(&std::fs::read_to_string(&whole).unwrap());
    assert_eq!(expected.lines().count(), 60);

    // A real kill: one thread, killed once a few lines are out.
    let out = dir.join("killed.jsonl");
    let part = lpvsid::study::partial_path(&out);
    let mut child = lpvsid_cmd()
        .env("RAYON_NUM_THREADS", "1")
        .args(args(&out))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(&part).map_or(0, |t| t.lines().count()) < 5 && t0.elapsed().as_secs() < 60 && !out.exists() {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    if out.exists() {
        eprintln!("the study finished before it could be killed; the cut-file case below still runs");
    } else {
        let kept = std::fs::read_to_string(&part).unwrap().lines().count();
        assert!(kept < 60, "killed midway: {kept} lines");
        let o = lpvsid_cmd().args(args(&out)).arg("--resume").output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(!part.exists());
        assert_eq!(without_timings(&std::fs::read_to_string(&out).unwrap()), expected, "resumed after a kill at {kept} lines");
    }

    // A partial file whose last line was cut mid-write.
    let text = std::fs::read_to_string(&whole).unwrap();
    let mut cut_at = 0;
    for _ in 0..17 {
        cut_at += text[cut_at..].find('\n').unwrap() + 1;
    }
    let cut = &text[..cut_at + 40];
    let out = dir.join("cut.jsonl");
    std::fs::write(lpvsid::study::partial_path(&out), cut).unwrap();
    std::fs::write(dir.join("cut-copy.jsonl"), cut).unwrap();
    let o = lpvsid_cmd().args(["summarize", dir.join("cut-copy.jsonl").to_str().unwrap()]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("17 runs\n"));
    assert_eq!(
        err.trim(),
        format!(
            "warning: {} line 18: the last line is cut (a study stopped while writing it); it is skipped",
            dir.join("cut-copy.jsonl").display()
        )
    );
    let o = lpvsid_cmd().args(args(&out)).arg("--resume").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("line 18: the last line is cut"));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("60 runs of verdult (shard 0/1) written to"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("(17 kept from the earlier study)"));
    assert_eq!(without_timings(&std::fs::read_to_string(&out).unwrap()), expected);

    // A cut line that is not the last is an error naming the file and line.
    let mid = format!("{}\n{}", &text[..cut_at + 40], &text[cut_at..]);
    std::fs::write(dir.join("mid.jsonl"), mid).unwrap();
    let o = lpvsid_cmd().args(["summarize", dir.join("mid.jsonl").to_str().unwrap()]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).starts_with(&format!("lpvsid: invalid results: {} line 18: ", dir.join("mid.jsonl").display())),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Every run of a study failing leaves error lines, not an empty file, and
/// a fail-fast study whose first run fails leaves no file at all; plot
/// refuses a file given twice, as summarize does.
#[test]
fn failing_studies_leave_no_empty_file_and_plots_refuse_duplicates() {
    let scratch = tmp("fail");
    let dir = scratch.path();
    let out = dir.join("runs.jsonl");
    let o = lpvsid_cmd()
        .args(["montecarlo", "--case", "verdult", "--runs", "3", "--samples", "5", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "a study of which every run failed is an error");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.starts_with(&format!(
            "lpvsid: all 3 runs failed (recorded as error lines in {}); the first, run 0: too few samples",
            out.display()
        )),
        "{err}"
    );
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(text.lines().count(), 3);
    let o = lpvsid_cmd().args(["summarize", out.to_str().unwrap()]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr)
            .starts_with("lpvsid: invalid results: no finished run: 3 runs failed and are not counted: run 0 (too few samples"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );

    let ff = dir.join("ff.jsonl");
    let o = lpvsid_cmd()
        .args(["montecarlo", "--case", "verdult", "--runs", "3", "--samples", "5", "--fail-fast", "--out", ff.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no run had finished, so no results file was written"), "{err}");
    assert!(!ff.exists() && !lpvsid::study::partial_path(&ff).exists());

    let good = dir.join("good.jsonl");
    let o = lpvsid_cmd()
        .args(["montecarlo", "--case", "verdult", "--runs", "2", "--samples", "500", "--out", good.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success());
    let png = dir.join("h.svg");
    let o = lpvsid_cmd()
        .args(["plot", "histogram", good.to_str().unwrap(), good.to_str().unwrap(), "--out", png.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("appears twice: was a file or shard given twice?"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!png.exists());
    // Failed runs are reported apart by plot, and the plot is drawn.
    let o = lpvsid_cmd()
        .args(["plot", "histogram", good.to_str().unwrap(), out.to_str().unwrap(), "--out", png.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).starts_with("note: 3 runs failed and are not counted"));
}

/// Each case's description (printed by `lpvsid cases`) states the method and
/// windows that `Case::default_params` really uses: a changed default
/// breaks this test until the description says it.
#[test]
fn case_descriptions_state_the_default_method_and_windows() {
    for case in lpvsid::study::Case::ALL {
        let p = case.default_params();
        let w = p.windows();
        let windows = if w.past == w.future {
            vec![format!("p = f = {}", w.past)]
        } else {
            vec![format!("p = {} f = {}", w.past, w.future), format!("p = {}, f = {}", w.past, w.future)]
        };
        let text = case.description();
        let method = format!("{} ", p.method().name());
        assert!(
            text.contains(&method) && windows.iter().any(|w| text.contains(w)),
            "{}: '{text}' should state {method}and {}",
            case.name(),
            windows[0]
        );
        assert!(text.contains(&format!("N = {}", case.default_experiment().0)), "{}: '{text}'", case.name());
    }
}

#[test]
fn a_run_may_identify_on_several_records() {
    use lpvsid::study::{run_one, run_seed};
    // Three records of 400 samples per run, identified together: the
    // model is the one identified on the joined records, the first record
    // is the one-record run's data, and the result says how many.
    let case = Case::Verdult;
    let opts = case.default_params();
    let one = run_one(case, 9, 2, 400, 1, Some(40.0), &opts).unwrap();
    let three = run_one(case, 9, 2, 400, 3, Some(40.0), &opts).unwrap();
    assert_eq!((one.records, three.records), (1, 3));
    let ex = case.generate_records(400, 3, Some(40.0), run_seed(9, 2)).unwrap();
    assert_eq!(ex.train.experiments().len(), 3);
    assert_eq!(ex.train.experiment(0).unwrap().y(), case.generate(400, Some(40.0), run_seed(9, 2)).unwrap().train.y());
    let direct = lpvsid::identify(&ex.train, &opts).unwrap();
    assert_eq!(three.singular_values, direct.projection.singular_values());
    // A one-record line is written as before (no "records" field); three
    // records are recorded.
    assert!(!serde_json::to_string(&one).unwrap().contains("\"records\""));
    assert!(serde_json::to_string(&three).unwrap().contains("\"records\":3"));
    // Three times the data: the validation VAF is no worse than one
    // record's beyond the 0.05 points of a draw's spread at 40 dB.
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(mean(&three.vaf) > mean(&one.vaf) - 0.05, "three records {:?} against one {:?}", three.vaf, one.vaf);
    assert!(matches!(case.generate_records(400, 0, None, 1), Err(lpvsid::Error::InvalidParameter { .. })));
}
