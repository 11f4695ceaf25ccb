//! Kernel row selection (thesis §4.7, Algorithm 4.5), done stably: a pivoted
//! partial Cholesky factorisation G ≈ L Lᵀ picks, one at a time, the kernel
//! row with the largest residual diagonal. Only the diagonal (O(Ñ) entries)
//! and the chosen rows are ever evaluated, so the work is O(M·Ñ) kernel
//! entries and the memory O(M·Ñ), never Ñ × Ñ. Periodic or piecewise-constant
//! scheduling makes G rank deficient, and a few rows then carry it all.

use crate::error::Result;
use crate::identify::params::Selection;
use crate::kernel::{KernelBackend, KernelData, KernelSpec};
use faer::Mat;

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
    /// The Cholesky factor L (Ñ × M): G ≈ L Lᵀ to the selection tolerance.
    pub factor: Mat<f64>,
    /// Whether the `max_rows` cap (memory) stopped a tolerance-based selection.
    pub capped: bool,
}

/// Selects kernel rows of `spec` by pivoted partial Cholesky until the
/// selection rule is met, at most `max_rows` rows.
///
/// `keep_rows`: also return the kernel rows G[pivots, :] (row selection
/// regresses on them; the low-rank route needs only the factor).
pub(super) fn select_rows(
    kd: &KernelData,
    spec: &KernelSpec,
    backend: &dyn KernelBackend,
    selection: Selection,
    max_rows: usize,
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
    let mut l_cols: Vec<Vec<f64>> = Vec::new();
    let mut rows: Vec<Vec<f64>> = Vec::new();
    while pivots.len() < limit {
        let (j, dj) = d.iter().copied().enumerate().fold((0, f64::MIN), |best, (i, v)| if v > best.1 { (i, v) } else { best });
        if !(dj > tol * dmax) {
            break;
        }
        let g = backend.gram_rows(kd, spec, &[j], 0..n)?;
        let row: Vec<f64> = (0..n).map(|b| g[(0, b)]).collect();
        // l = (G[j, :] − Σ_k L[:, k] L[j, k]) / √d_j
        let mut l = row.clone();
        for lk in &l_cols {
            let w = lk[j];
            if w != 0.0 {
                for (li, &v) in l.iter_mut().zip(lk) {
                    *li -= w * v;
                }
            }
        }
        let s = dj.sqrt();
        for li in l.iter_mut() {
            *li /= s;
        }
        for (di, &li) in d.iter_mut().zip(&l) {
            *di -= li * li;
        }
        d[j] = 0.0;
        for &p in &pivots {
            d[p] = 0.0;
        }
        pivots.push(j);
        l_cols.push(l);
        if keep_rows {
            rows.push(row);
        }
    }
    // The rank floor not reached within the cap: a tolerance-based selection
    // stopped early.
    let capped = matches!(selection, Selection::Tolerance(_))
        && pivots.len() == limit
        && limit < n
        && d.iter().copied().fold(0.0, f64::max) > tol * dmax;
    let m = pivots.len();
    let factor = Mat::from_fn(n, m, |a, k| l_cols[k][a]);
    drop(l_cols);
    let rows = Mat::from_fn(rows.len(), n, |i, b| rows[i][b]);
    Ok(Selected { pivots, rows, factor, capped })
}
