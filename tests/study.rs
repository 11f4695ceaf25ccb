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
