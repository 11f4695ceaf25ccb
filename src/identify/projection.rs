//! [`Projection`]: Γ·K·Z0 (f·l × Ñ), its thin SVD (eq. B.6 / 4.11), order
//! selection and the state sequence X = Σ_n V_nᵀ (eq. B.7 / 4.12).

use super::params::Checked;
use super::periodic::{PeriodicParts, PeriodicReport, PeriodicStates, Projected};
use super::plan::Plan;
use super::prepare::Scales;
use crate::error::{Error, Result};
use crate::solve::SolveReport;
use faer::{Mat, MatRef};

/// What a bound problem holds and its projection keeps, to realise models
/// by itself: the working (shaped and scaled) data, the scales to undo, the
/// data's sample time, the plan and the checked parameters.
#[derive(Clone, Debug)]
pub(crate) struct Bound {
    pub(crate) work: crate::data::Dataset,
    pub(crate) scales: Option<Scales>,
    pub(crate) sample_time: Option<f64>,
    pub(crate) plan: Plan,
    pub(crate) params: Checked,
    /// What the data themselves make doubtful (an input that never moves).
    pub(crate) data_warnings: Vec<String>,
    /// The operating point removed from the working data (`offsets = estimate`).
    pub(crate) offsets: Option<crate::model::Offsets>,
    /// What planning computed from the working data for the route.
    pub(crate) prepared: super::plan::Prepared,
}

/// What a projection keeps beyond Γ·K·Z0 and its singular values, by method.
#[derive(Clone, Debug)]
enum Parts {
    /// LTI and LPV methods: the right singular vectors V of Γ·K·Z0
    /// (Ñ × min(f·l, Ñ)), which give the states X = Σ_n V_nᵀ.
    Subspace { v: Mat<f64> },
    /// LTI and LPV methods on long records: the left singular vectors U
    /// (f·l × f·l), which give the same states as U_nᵀ·Γ·K·Z0 (= Σ_n V_nᵀ)
    /// without V's Ñ × f·l values.
    Left { u: Mat<f64> },
    /// Periodic methods: the phases' SVDs, Θ (or M) and what the common
    /// basis needs.
    Periodic(Box<PeriodicParts>),
}

/// The expensive, order-independent part of an identification.
#[derive(Clone, Debug)]
pub struct Projection {
    gamma_k_z0: crate::data::Packed,
    parts: Parts,
    s: Vec<f64>,
    past: usize,
    future: usize,
    outputs: usize,
    reports: Vec<SolveReport>,
    backend: Option<String>,
    route: Option<&'static str>,
    bound: Option<Box<Bound>>,
    /// Each column's window start where the data hold several experiments
    /// (`None`: column k starts at sample k).
    starts: Option<Vec<usize>>,
}

impl Projection {
    /// Builds the projection from Γ·K·Z0 (f·l × Ñ) by a thin SVD.
    /// `reports` records what each regression chose (rank, λ, GCV curve).
    pub(crate) fn new(gamma_k_z0: Mat<f64>, past: usize, future: usize, outputs: usize, reports: Vec<SolveReport>) -> Result<Self> {
        // Packed: f·l rows without faer's padding of each column to 8
        // values (9 rows took 16·Ñ values).
        Self::from_packed(crate::data::Packed::from_mat(gamma_k_z0.as_ref()), past, future, outputs, reports)
    }

    /// [`Self::new`] from Γ·K·Z0 already packed.
    pub(crate) fn from_packed(
        gamma_k_z0: crate::data::Packed,
        past: usize,
        future: usize,
        outputs: usize,
        reports: Vec<SolveReport>,
    ) -> Result<Self> {
        let svd_error = |e| Error::decomposition("SVD of Γ·K·Z0 (eq. B.6)", e);
        let (fl, nt) = gamma_k_z0.as_ref().shape();
        // On long records, the singular values and left vectors from the
        // blocked QR of (Γ·K·Z0)ᵀ = Q·R (R = U_R S V_Rᵀ, so Γ·K·Z0 = V_R S
        // (Q U_R)ᵀ: its left vectors are V_R). The wide SVD below streamed
        // the f·l × Ñ matrix from memory through its own QR and formed V
        // (185 ms at Ñ = 10⁶, against 15 ms this way, measured).
        if nt > crate::linalg::BLOCKED_ABOVE && fl > 0 {
            let r = crate::linalg::tall_r(nt, fl, |range, mut out| {
                for (k, c) in range.enumerate() {
                    for (i, v) in gamma_k_z0.column(c).iter().enumerate() {
                        out[(k, i)] = *v;
                    }
                }
            });
            if r.as_ref().is_all_finite() {
                let (_, s, u) = crate::linalg::thin_svd(r.as_ref()).map_err(svd_error)?;
                let parts = Parts::Left { u };
                return Ok(Self::bare(gamma_k_z0, parts, s, (past, future, outputs), reports));
            }
        }
        // Through linalg::thin_svd with faer's own thin scratch: faer's
        // `Mat::thin_svd` of this wide matrix asked for Ñ²-sized scratch
        // (1.9 GiB of allocation at Ñ = 12 000, measured), which a long
        // record cannot get.
        let (_, s, v) = crate::linalg::thin_svd(gamma_k_z0.as_ref()).map_err(svd_error)?;
        Ok(Self::bare(gamma_k_z0, Parts::Subspace { v }, s, (past, future, outputs), reports))
    }

    /// A projection of these parts with no backend, route, binding or
    /// column starts yet; `windows` is (p, f, l).
    fn bare(gamma_k_z0: crate::data::Packed, parts: Parts, s: Vec<f64>, windows: (usize, usize, usize), reports: Vec<SolveReport>) -> Self {
        let (past, future, outputs) = windows;
        Projection { gamma_k_z0, parts, s, past, future, outputs, reports, backend: None, route: None, bound: None, starts: None }
    }

    /// A periodic projection (chapter 3): `gamma_k_z0` interleaves the phases'
    /// Γ_k·K_k·Z_k in time (each column in its phase's basis), `s` is the mean
    /// of the phases' singular values.
    pub(crate) fn periodic(projected: Projected, past: usize, future: usize, outputs: usize) -> Self {
        let Projected { gamma_k_z0, s, reports, parts } = projected;
        Self::bare(
            crate::data::Packed::from_mat(gamma_k_z0.as_ref()),
            Parts::Periodic(Box::new(parts)),
            s,
            (past, future, outputs),
            reports,
        )
    }

    pub(crate) fn periodic_parts(&self) -> Option<&PeriodicParts> {
        match &self.parts {
            Parts::Periodic(p) => Some(p),
            Parts::Subspace { .. } | Parts::Left { .. } => None,
        }
    }

    /// For a periodic projection, what the common-basis step found at order
    /// n (phase group sizes, canonical correlations, the misfit before and
    /// after refinement); `None` for the other methods. Its `quality` is
    /// `None`: the checks need the realised model, so only the
    /// identification's own report (`Identified::periodic`) has them.
    pub fn periodic_report(&self, n: usize) -> Option<Result<PeriodicReport>> {
        self.periodic_states(n).map(|r| r.map(|s| s.report))
    }

    fn periodic_states(&self, n: usize) -> Option<Result<PeriodicStates>> {
        self.periodic_parts().map(|p| {
            self.check_order(n)?;
            p.states(&p.order(n)?)
        })
    }

    /// Γ·K·Z0, block rows i = 0..f-1 of l rows each, one column per regression
    /// sample k = 0..Ñ-1 (time p + k).
    pub fn gamma_k_z0(&self) -> MatRef<'_, f64> {
        self.gamma_k_z0.as_ref()
    }

    /// Singular values of Γ·K·Z0, largest first (min(f·l, Ñ) of them); for
    /// a periodic projection, the mean over the phases of each phase's.
    pub fn singular_values(&self) -> &[f64] {
        &self.s
    }

    /// What each regression chose (one for PBSIDopt, f for PBSID): the
    /// numerical rank of an unregularised solve (below the number of
    /// regressors means a minimum-norm solution), the λ or TSVD rank, and the
    /// GCV curve.
    pub fn reports(&self) -> &[SolveReport] {
        &self.reports
    }

    /// The backend that did the projection's work (the kernels, the primal
    /// Gram or Θ), e.g. "cpu-f64" or "gpu-f64 (adapter name)"; recorded by
    /// every method.
    pub fn backend(&self) -> Option<&str> {
        self.backend.as_deref()
    }

    /// The route the planner chose for the regressions, e.g. "primal" or
    /// "low-rank kernel" (see [`Route`](super::Route)).
    pub fn route(&self) -> Option<&'static str> {
        self.route
    }

    pub(crate) fn with_route(mut self, route: &'static str) -> Self {
        self.route = Some(route);
        self
    }

    pub(crate) fn bind(mut self, bound: Bound) -> Self {
        self.bound = Some(Box::new(bound));
        self
    }

    /// What the problem bound: every projection the pipeline hands out has it.
    pub(crate) fn bound(&self) -> &Bound {
        self.bound.as_deref().expect("Problem::project binds every projection it returns")
    }

    /// The checked parameters it was made with.
    pub fn params(&self) -> &Checked {
        &self.bound().params
    }

    /// The plan it was made along.
    pub fn plan(&self) -> &Plan {
        &self.bound().plan
    }

    /// The working (shaped and scaled) data it was made from.
    pub fn data(&self) -> &crate::data::Dataset {
        &self.bound().work
    }

    pub(crate) fn with_backend(mut self, name: String) -> Self {
        self.backend = Some(name);
        self
    }

    /// The time index of the first state column (= the past window p).
    pub fn first_sample(&self) -> usize {
        self.past
    }

    /// Records each column's window start, for the regressions of several
    /// experiments (the columns then skip the windows across joints).
    pub(crate) fn with_columns(mut self, starts: Option<Vec<usize>>) -> Self {
        self.starts = starts;
        self
    }

    /// The sample time of each state column of [`Projection::states`]:
    /// p + k for column k of a single record; for several experiments the
    /// column's own window start + p (increasing, with a gap at each joint,
    /// so the state equation never pairs states of two experiments).
    pub fn state_times(&self) -> Vec<usize> {
        let nt = self.gamma_k_z0.as_ref().ncols();
        match &self.starts {
            Some(s) => s.iter().map(|&k| k + self.past).collect(),
            None => (self.past..self.past + nt).collect(),
        }
    }

    /// The largest order this projection supports: min(f·l, Ñ).
    pub fn max_order(&self) -> usize {
        self.s.len()
    }

    /// The order at the largest gap between consecutive singular values,
    /// measured as the ratio σ_n / σ_{n+1} (values below ε·σ_1 count as
    /// ε·σ_1, so exact zeros cannot produce infinite ratios).
    pub fn largest_gap_order(&self) -> usize {
        largest_gap(&self.s)
    }
}

/// The order at the largest gap of singular values `s` (largest first), as
/// [`Projection::largest_gap_order`].
pub(crate) fn largest_gap(s: &[f64]) -> usize {
    if s.len() < 2 || s[0] <= 0.0 {
        return 1;
    }
    let floor = s[0] * f64::EPSILON;
    (0..s.len() - 1)
        .map(|i| (i + 1, s[i].max(floor) / s[i + 1].max(floor)))
        .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
        .map_or(1, |(n, _)| n)
}

impl Projection {
    /// The state sequence X = Σ_n V_nᵀ (n × Ñ): x_{p+k} in column k, in the
    /// basis fixed by the SVD. For a periodic projection: the states in the
    /// common basis, one column per grouped window start in time order (all
    /// Ñ unless almost-periodic grouping left samples out).
    pub fn states(&self, n: usize) -> Result<Mat<f64>> {
        self.check_order(n)?;
        match &self.parts {
            Parts::Periodic(p) => Ok(p.states(&p.order(n)?)?.states),
            Parts::Subspace { v } => Ok(Mat::from_fn(n, v.nrows(), |i, k| self.s[i] * v[(k, i)])),
            Parts::Left { u } => {
                use rayon::prelude::*;
                let g = &self.gamma_k_z0;
                let mut x = Mat::zeros(n, g.as_ref().ncols());
                const CHUNK: usize = 4096;
                // U's first n columns row by row (ur[r·n + i] = U[r, i]). Each
                // entry is the dot product of U's column with G's, summed
                // r = 0, 1, … from −0.0 without fused multiply-adds (as an
                // iterator's sum takes it), the n sums of a column side by
                // side: independent chains, where one sum at a time waited
                // on each addition.
                let fl = u.nrows();
                let ur: Vec<f64> = (0..fl).flat_map(|r| (0..n).map(move |i| u[(r, i)])).collect();
                x.as_mut().par_col_chunks_mut(CHUNK).enumerate().for_each(|(c, mut part)| {
                    for j in 0..part.ncols() {
                        let col = g.column(c * CHUNK + j);
                        let dst =
                            part.as_mut().col_mut(j).try_as_col_major_mut().expect("a column of a matrix is contiguous").as_slice_mut();
                        dst.fill(-0.0);
                        for (w, &b) in ur.chunks_exact(n).zip(col) {
                            for (d, &a) in dst.iter_mut().zip(w) {
                                *d += a * b;
                            }
                        }
                    }
                });
                Ok(x)
            }
        }
    }

    pub(crate) fn check_order(&self, n: usize) -> Result<()> {
        if n == 0 {
            return Err(Error::param("order", "the order must be at least 1"));
        }
        if n > self.future * self.outputs {
            return Err(Error::OrderTooLarge { order: n, max: self.future * self.outputs, future: self.future, outputs: self.outputs });
        }
        if n > self.s.len() {
            return Err(Error::param("order", format!("order {n} exceeds the {} regression columns", self.s.len())));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On a long record the projection's SVD goes through the blocked QR of
    /// (Γ·K·Z0)ᵀ and keeps U instead of V. Against the wide SVD of the same
    /// matrix: the singular values within 1e-12 relative, and the states
    /// Σ_n V_nᵀ row by row up to each row's sign within 1e-10 of the row's
    /// size. Both are backward-stable factorisations of a matrix whose
    /// singular values are 1 to 1e-3 with gaps of at least 30 %, so they
    /// agree to about ε·σ₁/gap·√Ñ ≈ 1e-13; the tolerances leave room and
    /// are far below a wrong vector or a dropped block (O(1)).
    #[test]
    fn blocked_svd_gives_the_wide_svds_values_and_states() {
        let (fl, nt) = (9, crate::linalg::BLOCKED_ABOVE + 4_321);
        let mut s = 0x2545_F491_4F6C_DD1Du64;
        let mut noise = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        };
        let raw = Mat::from_fn(fl, nt, |_, _| noise());
        // Rows scaled 1, 0.7, 0.49, …: well separated singular values.
        let gkz = Mat::from_fn(fl, nt, |i, k| 0.7f64.powi(i as i32 * 2) * raw[(i, k)] + 0.1 * raw[((i + 1) % fl, k)]);
        let (_, s_wide, v) = crate::linalg::thin_svd(gkz.as_ref()).unwrap();
        let proj = Projection::new(gkz.clone(), 3, 3, 3, Vec::new()).unwrap();
        assert!(matches!(proj.parts, Parts::Left { .. }), "a long record takes the blocked route");
        for (a, b) in proj.singular_values().iter().zip(&s_wide) {
            assert!((a - b).abs() <= 1e-12 * b, "singular value {a} against {b}");
        }
        let n = 5;
        let x = proj.states(n).unwrap();
        for i in 0..n {
            let wide: Vec<f64> = (0..nt).map(|k| s_wide[i] * v[(k, i)]).collect();
            let sign = if (0..nt).map(|k| x[(i, k)] * wide[k]).sum::<f64>() < 0.0 { -1.0 } else { 1.0 };
            let err = (0..nt).map(|k| (sign * x[(i, k)] - wide[k]).abs()).fold(0.0, f64::max);
            let size = wide.iter().map(|w| w.abs()).fold(0.0, f64::max);
            assert!(err <= 1e-10 * size, "state row {i}: {err} against {size}");
        }
    }
}
