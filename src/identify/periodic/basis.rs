//! Step 4 of the periodic methods: the common-basis candidates (the CCA
//! basis, the CCA without one canonical direction, the refined bases) and
//! the refinement of the transformations by Levenberg–Marquardt on T alone
//! (the misfit's analytic Jacobian, `misfit.rs`) or jointly with the LPV
//! matrices (`joint.rs`), from several starts.

use super::joint::Local;
use super::local::LocalModels;
use super::misfit::{orthonormal, Misfit};
use super::{BasisFindings, PeriodicParts, PeriodicReport, PeriodicStates};
use crate::error::{Error, Result};
use crate::identify::params::Basis;
use crate::linalg::mul_seq;
use crate::solve::lm::{LmProblem, LmSettings};
use faer::{Mat, MatRef};
use rayon::prelude::*;

/// What every common-basis candidate of one order shares, computed once
/// per identification and order: the phases' states, the CCA's canonical
/// directions, the local models (full, and their error estimate from
/// alternate periods) and the local models' one-period transition radius.
pub(crate) struct OrderParts {
    n: usize,
    /// Z_k = Σ_k V_kᵀ (n rows), phase by phase.
    z: Vec<Mat<f64>>,
    /// Every canonical direction of the CCA (n π rows, T_0 … T_{π−1}
    /// stacked), best first, and the 2n largest correlations.
    directions: Mat<f64>,
    correlations: Vec<f64>,
    lm: LocalModels,
    error: LocalModels,
    /// The misfit's natural size: the local models themselves.
    scale: f64,
    local_radius: Option<f64>,
}

impl OrderParts {
    /// The canonical directions `subset` (columns of [`OrderParts::directions`]).
    fn pick(&self, subset: &[usize]) -> Mat<f64> {
        Mat::from_fn(self.directions.nrows(), subset.len(), |i, j| self.directions[(i, subset[j])])
    }

    fn local<'a>(&'a self, parts: &'a PeriodicParts) -> Local<'a> {
        let lm = &self.lm;
        Local { a: &lm.a, b: &lm.b, k: &lm.k, c: &lm.c, sched: &parts.sched, varying: parts.varying }
    }
}

impl PeriodicParts {
    /// The parts every candidate basis of order n shares.
    pub(crate) fn order(&self, n: usize) -> Result<OrderParts> {
        if let Some((k, ph)) = self.phases.iter().enumerate().find(|(_, ph)| ph.s.len() < n) {
            return Err(Error::param("order", format!("order {n} exceeds the {} singular values of phase {k}", ph.s.len())));
        }
        let z = self.local_states(n);
        let (directions, correlations) = self.cca(n)?;
        let (lm, error) = self.local_models_and_error(&z)?;
        let norm = |v: &[Mat<f64>]| v.iter().map(|x| x.squared_norm_l2()).sum::<f64>();
        let scale = (norm(&lm.a) + norm(&lm.b) + norm(&lm.k) + norm(&lm.c)).sqrt().max(f64::MIN_POSITIVE);
        let mut out = OrderParts { n, z, directions, correlations, lm, error, scale, local_radius: None };
        out.local_radius = out.local(self).transition_radius().ok();
        Ok(out)
    }

    /// The common-basis states for order n: the CCA basis (`--basis cca`),
    /// or the refined one — by Levenberg–Marquardt on T alone where n²π is
    /// small enough, jointly on T and the LPV matrices beyond.
    pub(crate) fn states(&self, o: &OrderParts) -> Result<PeriodicStates> {
        let n = o.n;
        let refine = match self.basis {
            Basis::Cca => Refine::No,
            _ if n * n * self.period <= LM_MAX_UNKNOWNS => Refine::Lm,
            _ => Refine::Joint,
        };
        self.states_from(o, refine, &(0..n).collect::<Vec<_>>())
    }

    /// Whether [`Basis::Auto`] asks for both bases to be realised and compared.
    pub(crate) fn compare_bases(&self) -> bool {
        self.basis == Basis::Auto
    }

    /// With `--basis auto`, the other candidates, each with its name: the
    /// CCA basis from n of the n + 1 leading canonical directions (each of
    /// the n leading ones left out in turn; where the intersection is larger
    /// than n the n-th and (n+1)-th correlations are both near 1 and the
    /// leading n need not be the right ones), unrefined; and, where the
    /// primary refinement was Levenberg–Marquardt on T alone, the joint one
    /// (the two minimise the misfit in different gauges and reach different
    /// minima: on §3.8.2 the joint gauge T_0 = I gave mean VAF 99.8 % where
    /// LM on the orthonormalised T gave 95 %, on §3.8.1 the reverse).
    pub(crate) fn alternatives(&self, o: &OrderParts) -> Vec<(String, Result<PeriodicStates>)> {
        let n = o.n;
        let leading: Vec<usize> = (0..n).collect();
        let mut out = vec![("cca".to_string(), self.states_from(o, Refine::No, &leading))];
        let dirs = self.phases[0].u.ncols().min(self.target_cols).min(n * self.period);
        if dirs > n {
            for skip in 0..n {
                let subset: Vec<usize> = (0..=n).filter(|&j| j != skip).collect();
                out.push((format!("cca without canonical direction {}", skip + 1), self.states_from(o, Refine::No, &subset)));
            }
        }
        if n * n * self.period <= LM_MAX_UNKNOWNS {
            out.push((JOINT_NAME.to_string(), self.states_from(o, Refine::Joint, &leading)));
        }
        out
    }

    fn states_from(&self, o: &OrderParts, refine: Refine, subset: &[usize]) -> Result<PeriodicStates> {
        let phi = o.pick(subset);
        let misfit_cca = self.basis_cost(o, phi.as_ref())?;
        let mut found = Search { t: orthonormal(phi.as_ref()), misfit: misfit_cca, start_misfits: Vec::new(), starts_total: 0 };
        match refine {
            Refine::Lm => self.search_lm(o, &phi, &mut found)?,
            Refine::Joint => self.search_joint(o, &phi, &mut found)?,
            Refine::No => {}
        }
        let (states, times, condition, left_out) = self.common_states(o, found.t.as_ref(), refine)?;
        let (t, misfit_refined, start_misfits, starts_total) = (found.t, found.misfit, found.start_misfits, found.starts_total);
        let lm = &o.lm;
        let report = PeriodicReport {
            groups: self.phases.iter().map(|ph| ph.starts.len()).collect(),
            unassigned: self.unassigned,
            canonical_correlations: o.correlations.clone(),
            misfit_cca,
            misfit_refined,
            // The model's half: `BasisFindings::into_quality`, once realised.
            quality: None,
            chosen: match refine {
                _ if misfit_refined >= misfit_cca => "cca",
                Refine::Joint => JOINT_NAME,
                _ => "refined",
            }
            .to_string(),
        };
        let findings = BasisFindings {
            noise_floor: self.basis_floor(o, t.as_ref())?,
            starts_skipped: starts_total - start_misfits.len(),
            start_misfits,
            local_transition_radius: o.local_radius,
            innovation_variance: lm.innovation_variance.clone(),
            transformation_condition: condition,
            phases_left_out: left_out,
        };
        Ok(PeriodicStates { states, times: times.iter().map(|t| t + self.past).collect(), report, findings })
    }

    /// The misfit of the local models in basis `t`, relative to their scale.
    fn basis_cost(&self, o: &OrderParts, t: MatRef<'_, f64>) -> Result<f64> {
        Ok(self.misfit(&o.lm, t)?.iter().map(|x| x * x).sum::<f64>().sqrt() / o.scale)
    }

    /// The noise floor in a basis: the misfit of the local models' error estimate.
    fn basis_floor(&self, o: &OrderParts, t: MatRef<'_, f64>) -> Result<f64> {
        Ok(self.misfit(&o.error, t)?.iter().map(|x| x * x).sum::<f64>().sqrt() / o.scale)
    }

    /// A start whose misfit is within FLOOR_FACTOR of its noise floor ends
    /// the search: no basis can fit the local models much better than their
    /// own estimation error allows.
    fn at_floor(&self, o: &OrderParts, misfit: f64, t: MatRef<'_, f64>) -> Result<bool> {
        Ok(misfit <= FLOOR_FACTOR * self.basis_floor(o, t)?)
    }

    /// The refinement on T alone (Levenberg–Marquardt on the misfit).
    fn search_lm(&self, o: &OrderParts, phi: &Mat<f64>, found: &mut Search) -> Result<()> {
        let (pi, n) = (self.period, o.n);
        let local = o.local(self);
        // Several starts, as the misfit has local minima: the CCA basis,
        // and fixed combinations of the 2n leading canonical directions
        // (each n of the n + 1 leading ones; then a deterministic
        // pseudo-random mix of all 2n). The lowest misfit wins.
        let wide: Vec<usize> = (0..(2 * n).min(self.phases[0].u.ncols().min(n * pi))).collect();
        let all = o.pick(&wide);
        let mut starts = vec![phi.clone()];
        for skip in 0..n.min(wide.len().saturating_sub(n)) {
            let cols: Vec<usize> = (0..=n).filter(|&j| j != skip).collect();
            starts.push(Mat::from_fn(all.nrows(), n, |i, j| all[(i, cols[j])]));
        }
        starts.extend(canonical_mixes(&all, n, 4));
        if !self.varying.a.varies() {
            if let Ok(s) = local.monodromy_starts() {
                starts.extend(s.iter().map(|s| stack(s, n)));
            }
        }
        found.starts_total = starts.len();
        // The minima reached so far (orthonormal): a later start that
        // comes within BASIN_JOIN of one ends there (`OnTransformations::done`).
        let mut minima: Vec<Mat<f64>> = Vec::new();
        for start in starts {
            let refined = levenberg_marquardt(&self.misfit_of(), &o.lm, orthonormal(start.as_ref()).as_ref(), &minima)?;
            let q = orthonormal(refined.as_ref());
            let c = self.basis_cost(o, refined.as_ref())?;
            found.start_misfits.push(Some(c));
            if c < found.misfit {
                found.t = q.clone();
                found.misfit = c;
            }
            if !joins(&minima, q.as_ref()) {
                minima.push(q);
            }
            if self.at_floor(o, found.misfit, found.t.as_ref())? {
                break;
            }
        }
        Ok(())
    }

    /// The joint refinement of T and the LPV matrices.
    fn search_joint(&self, o: &OrderParts, phi: &Mat<f64>, found: &mut Search) -> Result<()> {
        let (pi, n) = (self.period, o.n);
        let local = o.local(self);
        // Joint Levenberg–Marquardt (periodic_joint.rs) from the CCA basis,
        // from the start that takes C and K as nearly constant and, for a
        // constant A, from the monodromy matrix's π-th root.
        // The monodromy start first: where it exists (a constant A) it
        // is the one that needs no luck, and reaching the floor from it
        // saves the others (§3.9: 9 iterations against 100 each).
        let split = |s: &Mat<f64>| (0..pi).map(|k| s.as_ref().subrows(k * n, n).to_owned()).collect::<Vec<_>>();
        let monodromy = if self.varying.a.varies() { Vec::new() } else { local.monodromy_starts().unwrap_or_default() };
        let have_monodromy = !monodromy.is_empty();
        let family = monodromy.len();
        let mut starts: Vec<Vec<Mat<f64>>> = monodromy;
        starts.push(split(phi));
        if let Ok(s) = local.output_start() {
            starts.push(s);
        }
        if n * n * pi > LM_MAX_UNKNOWNS && !have_monodromy {
            // As the primary refinement without the monodromy start: also
            // fixed pseudo-random mixes of the 3n leading canonical
            // directions. On the §3.9 turbine (solved with a constant A,
            // where the monodromy start is the one that reaches the noise
            // floor) the CCA and output starts ended in a wrong basin in
            // about half the runs, and two of four mixes fixed run 1.
            let wide: Vec<usize> = (0..(3 * n).min(self.phases[0].u.ncols().min(n * pi))).collect();
            let all = o.pick(&wide);
            starts.extend(canonical_mixes(&all, n, JOINT_EXTRA_STARTS).iter().map(split));
        }
        found.starts_total = starts.len();
        for (i, start) in starts.into_iter().enumerate() {
            let Ok(refined) = local.refine_joint(&start, JOINT_RELATIVE_DECREASE, JOINT_MAX_ITERATIONS) else {
                found.start_misfits.push(None);
                continue;
            };
            let stacked = stack(&refined, n);
            let c = self.basis_cost(o, stacked.as_ref())?;
            found.start_misfits.push(Some(c));
            if c < found.misfit {
                found.t = orthonormal(stacked.as_ref());
                found.misfit = c;
            }
            // Not inside the monodromy family: its roots are the alternatives.
            if i + 1 >= family && self.at_floor(o, found.misfit, found.t.as_ref())? {
                break;
            }
        }
        Ok(())
    }

    /// The states T_k⁻¹ Z_k of every phase in the common basis `t`, in time
    /// order, leaving out (refined bases only) the phases whose
    /// transformation is far worse conditioned than the others'; with the
    /// largest condition and the phases left out.
    fn common_states(&self, o: &OrderParts, t: MatRef<'_, f64>, refine: Refine) -> Result<CommonStates> {
        let (pi, n, z) = (self.period, o.n, &o.z);
        let mut states = Mat::zeros(n, 0);
        let mut per_phase = Vec::with_capacity(pi);
        let mut conditions = Vec::with_capacity(pi);
        for (kk, zk) in z.iter().enumerate() {
            let tk = t.subrows(kk * n, n).to_owned();
            let sv = tk.singular_values().map_err(|e| Error::decomposition("SVD of a common-basis transformation", e))?;
            if sv.is_empty() || !(sv[sv.len() - 1] > 1e-10 * sv[0]) {
                return Err(Error::Numerical(format!(
                    "the common-basis transformation of phase {kk} is singular: the intersection is not determined (try a larger `nu2`)"
                )));
            }
            conditions.push(sv[0] / sv[sv.len() - 1]);
            use faer::prelude::*;
            per_phase.push(tk.partial_piv_lu().solve(zk));
        }
        // A phase whose transformation is far worse conditioned than the
        // others' has states T_k⁻¹ Z_k with its noise amplified by that
        // condition; the realisation leaves such phases out (the others
        // still hold every µ the model needs when π > m + 2). Refined bases
        // only: `--basis cca` stays the thesis's algorithm (Fig. 3.5's ν2
        // study is about it).
        let condition = conditions.iter().copied().fold(1.0, f64::max);
        let median = {
            let mut c = conditions.clone();
            c.sort_by(|a, b| a.total_cmp(b));
            c[c.len() / 2]
        };
        let left_out: Vec<usize> = if refine != Refine::No && pi > self.sched[0].len() + 2 {
            (0..pi).filter(|&k| conditions[k] > CONDITION_LEAVE_OUT * median).collect()
        } else {
            Vec::new()
        };
        let times: Vec<usize> = (0..self.slot.len()).filter(|&t| self.slot[t].is_some_and(|(k, _)| !left_out.contains(&k))).collect();
        states.resize_with(n, times.len(), |_, _| 0.0);
        for (j, &t) in times.iter().enumerate() {
            let (k, c) = self.slot[t].expect("filtered");
            states.as_mut().col_mut(j).copy_from(per_phase[k].col(c));
        }
        Ok((states, times, condition, left_out))
    }
}

/// What the search for a refined basis has found so far: the best
/// transformation (orthonormal), its misfit, each start's misfit (`None`
/// for a failed start) and how many starts there were.
struct Search {
    t: Mat<f64>,
    misfit: f64,
    start_misfits: Vec<Option<f64>>,
    starts_total: usize,
}

/// The states in the common basis (n × columns), their times, the largest
/// condition of a T_k and the phases left out.
type CommonStates = (Mat<f64>, Vec<usize>, f64, Vec<usize>);

/// Per-phase transformations T_0 … T_{π−1} stacked into one nπ × n matrix.
fn stack(t: &[Mat<f64>], n: usize) -> Mat<f64> {
    Mat::from_fn(n * t.len(), n, |i, j| t[i / n][(i % n, j)])
}

/// `count` fixed pseudo-random mixes (I + uniform(−½, ½), xorshift from a
/// fixed seed, so every run gets the same ones) of the canonical directions
/// `all` (n π × d), n columns each: refinement starts beyond the CCA basis.
fn canonical_mixes(all: &Mat<f64>, n: usize, count: usize) -> Vec<Mat<f64>> {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    (0..count)
        .map(|_| {
            let mix = Mat::from_fn(all.ncols(), n, |i, j| if i == j { 1.0 } else { 0.0 } + next());
            all * &mix
        })
        .collect()
}

/// Which refinement of the CCA basis a candidate gets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Refine {
    No,
    Lm,
    Joint,
}

/// The name of the joint refinement's basis in reports and `basis_chosen`.
const JOINT_NAME: &str = "refined (joint Levenberg-Marquardt)";

/// Levenberg–Marquardt stops when one accepted step lowers the squared
/// misfit by less than this fraction: the misfit is a statistic of noisy
/// local models, and on the §3.8.1/§3.8.2 data the seventh digit is reached
/// after 20–40 iterations while the 1e-12 criterion used before ran a
/// further 100+ iterations without changing the chosen model.
const LM_RELATIVE_DECREASE: f64 = 1e-8;

/// Iteration cap of the Levenberg–Marquardt refinement.
const LM_MAX_ITERATIONS: usize = 150;

/// Beyond this many unknowns (n²π) the refinement is the joint one instead
/// of Levenberg–Marquardt on T alone, whose dense normal equations cost
/// (n²π)² per residual row and (n²π)³/3 per damped step (§3.8.1: 40
/// unknowns, §3.8.2: 162, the §3.9 wind turbine: 1715, where the joint
/// refinement's block-arrow structure is what makes it affordable).
const LM_MAX_UNKNOWNS: usize = 500;

/// The joint Levenberg–Marquardt stops when an accepted step lowers the
/// squared misfit by less than this fraction.
const JOINT_RELATIVE_DECREASE: f64 = 1e-10;
/// Iteration cap of the joint refinement: each iteration assembles and
/// factors the normal equations of (π − 1) n² + LPV unknowns (§3.9: 1 936,
/// ~0.3 s); on the §3.9 turbine the misfit is within 1 % of its floor
/// after ~60 iterations.
const JOINT_MAX_ITERATIONS: usize = 100;

/// A refinement start whose misfit is at most this multiple of its noise
/// floor (the misfit of the local models' own error estimate) ends the
/// search over starts. The floor leaves out the error of the phases' state
/// estimates, so a right basis sits above it: 1.7–1.8× on the §3.9 turbine,
/// 5–12× on §3.8.1 at 10 dB and 14–21× on §3.8.2. At 3× the §3.9 search
/// ended after the monodromy start in every run of a 100-run study (1.4 s
/// per identification instead of ~25 s), but on the data of
/// `tests/wind_turbine.rs` that start ends at 1.81× with a wrong π-th root
/// of the blade mode, where the output start reaches 1.79× with the right
/// one: the floor cannot tell them apart, so the search is cut only below
/// 1.5×, which none of these cases reaches.
const FLOOR_FACTOR: f64 = 3.0;

/// A phase whose transformation T_k has a condition number above this
/// multiple of the median over the phases is left out of the realisation.
const CONDITION_LEAVE_OUT: f64 = 5.0;

/// Extra starts of the joint refinement where it is the primary one.
const JOINT_EXTRA_STARTS: usize = 4;

/// The refinement on the stacked transformations alone: the misfit's
/// residual as a function of the nπ × n matrix T, with its analytic
/// Jacobian (`misfit.rs`; n²π unknowns, a few hundred at most) or, where a
/// regression matrix of the misfit is too ill conditioned for it, forward
/// differences (one residual per unknown, in parallel), and T
/// orthonormalised after every accepted step.
struct OnTransformations<'a> {
    misfit: &'a Misfit<'a>,
    local: &'a LocalModels,
    rows: usize,
    cols: usize,
    /// The minima earlier starts reached (orthonormal).
    minima: &'a [Mat<f64>],
}

/// A start whose orthonormal T comes this close to a minimum an earlier
/// start reached (‖Q − M Mᵀ Q‖_F, the distance between the column spaces)
/// ends there: it is in that minimum's basin, and the rest of its descent
/// would only reach the same misfit. On §3.8.2 (162 unknowns, 8 starts) six
/// starts end in one minimum; each comes within 3e-2 of it after 8–14 of
/// its 30–43 iterations, and two converged copies of that minimum differ by
/// 2e-5 to 4e-4 (the stopping rule's slack). Half the refinement's time
/// went to those descents.
const BASIN_JOIN: f64 = 3e-2;

/// Whether the orthonormal `q` lies within [`BASIN_JOIN`] of one of `minima`.
fn joins(minima: &[Mat<f64>], q: MatRef<'_, f64>) -> bool {
    minima.iter().any(|m| (q - m * mul_seq(m.transpose(), q)).norm_l2() < BASIN_JOIN)
}

impl OnTransformations<'_> {
    fn mat(&self, theta: &[f64]) -> Mat<f64> {
        Mat::from_fn(self.rows, self.cols, |i, j| theta[j * self.rows + i])
    }

    fn residual(&self, g: MatRef<'_, f64>) -> Result<Vec<f64>> {
        self.misfit.residual(self.local, g)
    }
}

/// The entries of `g` in column-major order.
fn column_major(g: MatRef<'_, f64>) -> Vec<f64> {
    g.col_iter().flat_map(|c| c.iter().copied().collect::<Vec<_>>()).collect()
}

fn sum_of_squares(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>()
}

impl LmProblem for OnTransformations<'_> {
    fn cost(&self, theta: &[f64]) -> Result<f64> {
        Ok(sum_of_squares(&self.residual(self.mat(theta).as_ref())?))
    }

    fn normal_equations(&self, theta: &[f64]) -> Result<(Mat<f64>, Mat<f64>)> {
        let (rows, np) = (self.rows, theta.len());
        let g = self.mat(theta);
        let (r, jac) = match self.misfit.residual_and_jacobian(self.local, g.as_ref()) {
            Some(rj) => rj,
            None => {
                let r = self.residual(g.as_ref())?;
                // The forward differences are independent: one per unknown, in parallel.
                let columns: Vec<Vec<f64>> = (0..np)
                    .into_par_iter()
                    .map(|p| {
                        let (i, j) = (p % rows, p / rows);
                        let h = 1e-7 * (1.0 + g[(i, j)].abs());
                        let mut gp = g.clone();
                        gp[(i, j)] += h;
                        Ok(self.residual(gp.as_ref())?.iter().zip(&r).map(|(a, b)| (a - b) / h).collect())
                    })
                    .collect::<Result<_>>()?;
                let jac = Mat::from_fn(r.len(), np, |row, p| columns[p][row]);
                (r, jac)
            }
        };
        let rv = Mat::from_fn(r.len(), 1, |i, _| r[i]);
        // The lower triangle is all the damped step reads (`LmProblem::damped_step`).
        let (jtj, jtr) = (crate::linalg::gram_lower_seq(jac.as_ref()), mul_seq(jac.transpose(), rv.as_ref()));
        Ok((jtj, jtr))
    }

    fn accept(&self, theta: Vec<f64>, _cost: f64) -> Result<(Vec<f64>, f64)> {
        // The misfit is invariant to T → T S: keep T orthonormal.
        let g = orthonormal(self.mat(&theta).as_ref());
        let cost = sum_of_squares(&self.residual(g.as_ref())?);
        Ok((column_major(g.as_ref()), cost))
    }

    fn done(&self, theta: &[f64]) -> bool {
        // θ is accepted, so already orthonormal.
        joins(self.minima, self.mat(theta).as_ref())
    }
}

/// The damping schedule of the refinement on T alone.
const ON_TRANSFORMATIONS: LmSettings = LmSettings {
    initial_lambda: 1e-3,
    shrink: 3.0,
    min_lambda: 1e-12,
    max_tries: usize::MAX,
    max_lambda: 1e12,
    relative_decrease: LM_RELATIVE_DECREASE,
    max_iterations: LM_MAX_ITERATIONS,
};

/// Levenberg–Marquardt on the stacked transformations from `start`, ending
/// early where it joins one of `minima` (earlier starts' ends).
fn levenberg_marquardt(misfit: &Misfit<'_>, local: &LocalModels, start: MatRef<'_, f64>, minima: &[Mat<f64>]) -> Result<Mat<f64>> {
    let problem = OnTransformations { misfit, local, rows: start.nrows(), cols: start.ncols(), minima };
    let theta = crate::solve::lm::levenberg_marquardt(&problem, column_major(start), &ON_TRANSFORMATIONS)?;
    Ok(problem.mat(&theta))
}
