#[test]
fn mm() {
    use faer::Mat;
    use rayon::prelude::*;
    let w = Mat::<f64>::from_fn(9, 420, |i, j| (i + j) as f64 * 1e-3);
    let z = Mat::<f64>::from_fn(420, 512, |i, j| ((i * 7 + j) % 13) as f64);
    let mut big = Mat::<f64>::zeros(9, 512 * 200);
    let t = std::time::Instant::now();
    big.as_mut().par_col_chunks_mut(512).for_each(|out| {
        faer::linalg::matmul::matmul(out, faer::Accum::Replace, &w, &z, 1.0, faer::Par::Seq);
    });
    let dt = t.elapsed().as_secs_f64() / 200.0;
    eprintln!("in par chunks: {:.3} ms per block", dt * 1e3);
    let t = std::time::Instant::now();
    for b in 0..200 {
        let out = big.as_mut().subcols_mut(b * 512, 512);
        faer::linalg::matmul::matmul(out, faer::Accum::Replace, &w, &z, 1.0, faer::Par::Seq);
    }
    let dt = t.elapsed().as_secs_f64() / 200.0;
    eprintln!("subcols seq: {:.3} ms per block", dt * 1e3);
    let mut small = Mat::<f64>::zeros(9, 512);
    let t = std::time::Instant::now();
    for _ in 0..200 {
        faer::linalg::matmul::matmul(small.as_mut(), faer::Accum::Replace, &w, &z, 1.0, faer::Par::Seq);
    }
    let dt = t.elapsed().as_secs_f64() / 200.0;
    eprintln!("fresh: {:.3} ms per block", dt * 1e3);
    let z2 = Mat::<f64>::from_fn(420, 512, |i, j| ((i * 7 + j) as f64).sin());
    let t = std::time::Instant::now();
    for _ in 0..200 {
        faer::linalg::matmul::matmul(small.as_mut(), faer::Accum::Replace, &w, &z2, 1.0, faer::Par::Seq);
    }
    let dt = t.elapsed().as_secs_f64() / 200.0;
    eprintln!("fresh, non-integer z: {:.3} ms per block", dt * 1e3);
}
