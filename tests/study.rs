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
    let opts = case.default_options();
    let all: Vec<RunResult> = run_study(case, 42, &shard_ids(6, 0, 1).unwrap(), 600, Some(40.0), &opts).unwrap().into_iter().map(strip).collect();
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
    let dir = std::env::temp_dir().join(format!("lpvsid-study-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let run = |threads: &str, shard: Option<&str>, name: &str| -> Vec<RunResult> {
        let out = dir.join(name);
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_lpvsid"));
        cmd.env("RAYON_NUM_THREADS", threads).args(["montecarlo", "--case", "verdult", "--runs", "6", "--samples", "600", "--seed", "9", "--out", out.to_str().unwrap()]);
        if let Some(s) = shard {
            cmd.args(["--shard", s]);
        }
        let o = cmd.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        lpvsid::study::read_results(&[out]).unwrap().into_iter().map(strip).collect()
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
