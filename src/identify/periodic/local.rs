//! The local periodic models in the phases' own bases (their misfit to one
//! LPV model, the refinement's cost, is in `misfit.rs`).

use super::PeriodicParts;
use crate::error::{Error, Result};
use crate::linalg::lstsq_rows;
use faer::Mat;

/// The local periodic models in the phases' own bases: for phase k,
/// y ≈ C'_k Z_k (+ D_k u) + ê and Z_{k+1} ≈ A'_k Z_k + B'_k u + K'_k ê.
pub(super) struct LocalModels {
    pub(super) a: Vec<Mat<f64>>,
    pub(super) b: Vec<Mat<f64>>,
    pub(super) k: Vec<Mat<f64>>,
    pub(super) c: Vec<Mat<f64>>,
    /// Per output: the variance of the output equations' residuals over
    /// all phases (the innovation variance, as the local models see it).
    pub(super) innovation_variance: Vec<f64>,
}

impl PeriodicParts {
    pub(super) fn local_states(&self, n: usize) -> Vec<Mat<f64>> {
        self.phases.iter().map(|ph| Mat::from_fn(n, ph.v.nrows(), |i, c| ph.s[i] * ph.v[(c, i)])).collect()
    }

    /// The local models and half the difference of the local models fitted
    /// on alternate periods (even and odd columns of each phase), with the
    /// full fit's innovation weights: an estimate of the full fit's
    /// estimation error (each half has twice its variance, so half their
    /// difference has the same), whose misfit in a basis is the part of
    /// the misfit the noise alone accounts for — the noise floor.
    pub(super) fn local_models_and_error(&self, z: &[Mat<f64>]) -> Result<(LocalModels, LocalModels)> {
        let (full, w) = self.local_models_on(z, &|_| true, None)?;
        let (even, _) = self.local_models_on(z, &|c| c % 2 == 0, Some(&w))?;
        let (odd, _) = self.local_models_on(z, &|c| c % 2 == 1, Some(&w))?;
        let half = |a: &[Mat<f64>], b: &[Mat<f64>]| a.iter().zip(b).map(|(x, y)| faer::Scale(0.5) * (x - y)).collect::<Vec<_>>();
        let error = LocalModels {
            a: half(&even.a, &odd.a),
            b: half(&even.b, &odd.b),
            k: half(&even.k, &odd.k),
            c: half(&even.c, &odd.c),
            innovation_variance: full.innovation_variance.clone(),
        };
        Ok((full, error))
    }

    /// The local models from the columns `keep` accepts, with the innovation
    /// weights given or (None) their own; returns the weights used.
    fn local_models_on(&self, z: &[Mat<f64>], keep: &dyn Fn(usize) -> bool, weights: Option<&[f64]>) -> Result<(LocalModels, Vec<f64>)> {
        let (n, r, l, pi) = (z[0].nrows(), self.inputs, self.outputs, self.period);
        let mut out = LocalModels { a: vec![], b: vec![], k: vec![], c: vec![], innovation_variance: vec![] };
        let mut e_power = vec![0.0; l];
        let mut e_count = 0usize;
        for (kk, ph) in self.phases.iter().enumerate() {
            // Transitions t → t + 1 with t + 1 grouped in phase k + 1.
            let pairs: Vec<(usize, usize)> = ph
                .starts
                .iter()
                .enumerate()
                .filter(|&(c, _)| keep(c))
                .filter_map(|(c, &t)| match self.slot.get(t + 1).copied().flatten() {
                    Some((k1, c1)) if k1 == (kk + 1) % pi => Some((c, c1)),
                    _ => None,
                })
                .collect();
            if pairs.len() <= n + r + l {
                return Err(Error::param(
                    "almost_periodic",
                    format!(
                        "phase {kk} has only {} transitions into phase {}; the local model needs more than {}",
                        pairs.len(),
                        (kk + 1) % pi,
                        n + r + l
                    ),
                ));
            }
            // Output equation first (y = C'_k Z_k + D_k u + e), then the state
            // equation on the innovation estimate ê, as in the realisation:
            // regressing on y itself would be rank deficient on noise-free
            // data (y a linear function of Z_k and u) and leave A'_k undetermined.
            // The output equation over the kept columns; ê is indexed by
            // the phase's column (zero where not kept).
            let kept: Vec<usize> = (0..ph.starts.len()).filter(|&c| keep(c)).collect();
            let cols = kept.len();
            let rows = n + if self.feedthrough { r } else { 0 };
            let reg = Mat::from_fn(rows, cols, |i, c| if i < n { z[kk][(i, kept[c])] } else { self.z_state[(i - n, ph.starts[kept[c]])] });
            let y = Mat::from_fn(l, cols, |o, c| self.z_state[(r + o, ph.starts[kept[c]])]);
            let cd = lstsq_rows(reg.as_ref(), y.as_ref(), &format!("local output equation of phase {kk}"))?.theta;
            let mut e_kept = &y - &cd * &reg;
            if e_kept.norm_l2() <= 1e-10 * y.norm_l2() {
                e_kept.fill(0.0);
            }
            for (o, p) in e_power.iter_mut().enumerate() {
                *p += e_kept.row(o).squared_norm_l2();
            }
            e_count += cols;
            let mut e_hat = Mat::zeros(l, ph.starts.len());
            for (c, &col) in kept.iter().enumerate() {
                e_hat.as_mut().col_mut(col).copy_from(e_kept.col(c));
            }
            let next = &z[(kk + 1) % pi];
            let reg = Mat::from_fn(n + r + l, pairs.len(), |i, j| {
                let (c, _) = pairs[j];
                if i < n {
                    z[kk][(i, c)]
                } else if i < n + r {
                    self.z_state[(i - n, ph.starts[c])]
                } else {
                    e_hat[(i - n - r, c)]
                }
            });
            let tgt = Mat::from_fn(n, pairs.len(), |i, j| next[(i, pairs[j].1)]);
            let abk = lstsq_rows(reg.as_ref(), tgt.as_ref(), &format!("local state equation of phase {kk}"))?.theta;
            out.a.push(abk.subcols(0, n).to_owned());
            out.b.push(abk.subcols(n, r).to_owned());
            out.k.push(abk.subcols(n + r, l).to_owned());
            out.c.push(cd.subcols(0, n).to_owned());
        }
        // K'_k's columns weighted by each innovation channel's RMS relative
        // to their mean: the misfit then measures K ê, the state change the
        // innovations cause, instead of gains on channels whose innovation
        // is (nearly) zero — noise-free outputs, where the gain is neither
        // determined nor of any effect (§3.9: generator speed and tower
        // velocities are measured without noise).
        out.innovation_variance = e_power.iter().map(|p| p / e_count.max(1) as f64).collect();
        let mean = e_power.iter().sum::<f64>() / (l * e_count.max(1)) as f64;
        let w: Vec<f64> = match weights {
            Some(w) => w.to_vec(),
            None if mean > 0.0 => e_power.iter().map(|p| (p / e_count as f64 / mean).sqrt()).collect(),
            None => vec![1.0; l],
        };
        for k in &mut out.k {
            for (j, wj) in w.iter().enumerate() {
                k.as_mut().col_mut(j).iter_mut().for_each(|x| *x *= wj);
            }
        }
        Ok((out, w))
    }
}
