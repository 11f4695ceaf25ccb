//! Kernel row selection (thesis §4.7, Algorithm 4.5), done stably: a pivoted
//! partial Cholesky factorisation G ≈ L Lᵀ picks, one at a time, the kernel
//! row with the largest residual diagonal. Only the diagonal (O(Ñ) entries)
//! and the chosen rows are ever evaluated, so the work is O(M·Ñ) kernel
//! entries and the memory O(M·Ñ), never Ñ × Ñ. Periodic or piecewise-constant
//! scheduling makes G rank deficient, and a few rows then carry it all.

use crate::error::Result;
use crate::identify::params::Selection;
use crate::kernel::{KernelBackend, KernelData, KernelSpec};
use faer::{Mat, MatRef};
use rayon::prelude::*;

/// Rank exhaustion: a residual diagonal below this fraction of the largest
/// diagonal entry is rounding noise (f64, kernel entries summed over ~10
/// products), and pivoting on it would divide by noise.
const RANK_FLOOR: f64 = 1e-13;

/// The rows a selection kept.
pub(super) struct Selected {
    /// Kernel row indices, in pivot order.
    pub pivots: Vec<usize>,
    /// G[pivots, 0..Ñ] (M × Ñ), when asked for (else 0 × Ñ).
    pub rows: Mat<f64>,
    /// The Cholesky factor L (Ñ × M), column major: G ≈ L Lᵀ to the
    /// selection tolerance ([`Selected::factor`]).
    factor: Vec<f64>,
    /// Ñ, the factor's rows.
    size: usize,
    /// Whether the `max_rows` cap (memory) stopped a tolerance-based selection.
    pub capped: bool,
}

impl Selected {
    /// The Cholesky factor L (Ñ × M).
    pub fn factor(&self) -> MatRef<'_, f64> {
        MatRef::from_column_major_slice(&self.factor, self.size, self.pivots.len())
    }
}

/// One column of the pivoted Cholesky factor from its kernel row: with
/// `earlier` the factor's first k columns (column major, `n` rows each),
/// `weights` their entries in the pivot's row and `s` the pivot's square
/// root, replaces `l` (the kernel row on entry) by
/// (l − Σ_k earlier[:, k]·weights[k]) / s and subtracts its squares from the
/// residual diagonal `d`. A chunk of entries at a time, so that the chunk
/// stays in cache while the earlier columns stream past it; each entry's
/// operations come in the same order as column by column. Its rate is the
/// planner's `stream` rate where the factor outgrows the cache
/// (`bench::measure_rates`).
pub(crate) fn update_column(earlier: &[f64], n: usize, weights: &[f64], s: f64, l: &mut [f64], d: &mut [f64]) {
    let update = |(c, (lc, dc)): (usize, (&mut [f64], &mut [f64]))| {
        let at = c * UPDATE_CHUNK;
        for (k, &w) in weights.iter().enumerate() {
            if w != 0.0 {
                for (li, &v) in lc.iter_mut().zip(&earlier[k * n + at..]) {
                    *li -= w * v;
                }
            }
        }
        for li in lc.iter_mut() {
            *li /= s;
        }
        for (di, &li) in dc.iter_mut().zip(lc.iter()) {
            *di -= li * li;
        }
    };
    if n > PARALLEL_UPDATE_ABOVE {
        l.par_chunks_mut(UPDATE_CHUNK).zip(d.par_chunks_mut(UPDATE_CHUNK)).enumerate().for_each(update);
    } else {
        l.chunks_mut(UPDATE_CHUNK).zip(d.chunks_mut(UPDATE_CHUNK)).enumerate().for_each(update);
    }
}

/// Entries per task of the factor's column update.
const UPDATE_CHUNK: usize = 4096;

/// Kernel sizes above which the column update runs on every thread.
const PARALLEL_UPDATE_ABOVE: usize = 1 << 15;

/// Selects kernel rows of `spec` by pivoted partial Cholesky until the
/// selection rule is met, at most `max_rows` rows.
///
/// `expected`: the rank the caller expects it to reach (room for that many
/// columns of the factor is reserved up front).
/// `keep_rows`: also return the kernel rows G[pivots, :] (row selection
/// regresses on them; the low-rank route needs only the factor).
pub(super) fn select_rows(
    kd: &KernelData,
    spec: &KernelSpec,
    backend: &dyn KernelBackend,
    selection: Selection,
    max_rows: usize,
    expected: usize,
    keep_rows: bool,
) -> Result<Selected> {
    let n = spec.size;
    let mut d: Vec<f64> = (0..n).map(|a| kd.entry(spec, a, a)).collect();
    let dmax = d.iter().copied().fold(0.0, f64::max);
    let (target, tol) = match selection {
        Selection::Count(m) => (m.min(n), RANK_FLOOR),
        Selection::Tolerance(e) => (n, e.max(RANK_FLOOR)),
        Selection::All => (n, RANK_FLOOR),
    };
    let limit = target.min(max_rows);
    let mut pivots = Vec::new();
    // L's columns one after the other (column major, n × pivots), room for
    // the `expected` count reserved where the system allows it, so that
    // the factor is not copied unless the rank goes past it.
    let mut factor: Vec<f64> = Vec::new();
    let _ = factor.try_reserve_exact(n.saturating_mul(expected.min(limit)));
    let mut rows: Vec<Vec<f64>> = Vec::new();
    while pivots.len() < limit {
        let (j, dj) = d.iter().copied().enumerate().fold((0, f64::MIN), |best, (i, v)| if v > best.1 { (i, v) } else { best });
        if !(dj > tol * dmax) {
            break;
        }
        let g = backend.gram_rows(kd, spec, &[j], 0..n)?;
        let k0 = pivots.len();
        factor.extend(g.row(0).iter().copied());
        if keep_rows {
            rows.push(factor[k0 * n..].to_vec());
        }
        // l = (G[j, :] − Σ_k L[:, k] L[j, k]) / √d_j, and d −= l².
        let (earlier, l) = factor.split_at_mut(k0 * n);
        let weights: Vec<f64> = (0..k0).map(|k| earlier[k * n + j]).collect();
        update_column(earlier, n, &weights, dj.sqrt(), l, &mut d);
        d[j] = 0.0;
        for &p in &pivots {
            d[p] = 0.0;
        }
        pivots.push(j);
    }
    // The rank floor not reached within the cap: a tolerance-based selection
    // stopped early.
    let capped = matches!(selection, Selection::Tolerance(_))
        && pivots.len() == limit
        && limit < n
        && d.iter().copied().fold(0.0, f64::max) > tol * dmax;
    let rows = Mat::from_fn(rows.len(), n, |i, b| rows[i][b]);
    Ok(Selected { pivots, rows, factor, size: n, capped })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The chunked column update, on one thread and on every thread (sizes
    /// either side of [`PARALLEL_UPDATE_ABOVE`]), does each entry's
    /// operations in the order of the plain column-by-column loop, so it
    /// agrees with that loop to the last bit.
    #[test]
    fn column_update_is_the_plain_loop_bit_for_bit() {
        for n in [1, 5, UPDATE_CHUNK + 3, PARALLEL_UPDATE_ABOVE + 2 * UPDATE_CHUNK + 11] {
            let k = 5;
            let earlier: Vec<f64> = (0..n * k).map(|i| ((i * 7919 % 1013) as f64 / 1013.0) - 0.5).collect();
            // One zero weight: that column is skipped, as in the factor.
            let weights = [0.3, 0.0, -1.7, 2.25, 1e-3];
            let s = 1.3;
            let row: Vec<f64> = (0..n).map(|i| ((i * 104_729 % 997) as f64 / 997.0) + 0.1).collect();
            let diag: Vec<f64> = (0..n).map(|i| 2.0 + (i % 11) as f64).collect();
            let (mut l, mut d) = (row.clone(), diag.clone());
            update_column(&earlier, n, &weights, s, &mut l, &mut d);
            let (mut lp, mut dp) = (row, diag);
            for (c, &w) in weights.iter().enumerate() {
                if w != 0.0 {
                    for (li, &v) in lp.iter_mut().zip(&earlier[c * n..(c + 1) * n]) {
                        *li -= w * v;
                    }
                }
            }
            for li in lp.iter_mut() {
                *li /= s;
            }
            for (di, &li) in dp.iter_mut().zip(&lp) {
                *di -= li * li;
            }
            assert!(l.iter().zip(&lp).all(|(a, b)| a.to_bits() == b.to_bits()), "n = {n}: column");
            assert!(d.iter().zip(&dp).all(|(a, b)| a.to_bits() == b.to_bits()), "n = {n}: diagonal");
        }
    }
}
