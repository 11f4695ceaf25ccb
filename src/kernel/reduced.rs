//! A primal regressor without its exactly dependent rows.
//!
//! Each run of rows of a [`PrimalLayout`] is kron(P(k), s_{k+t}): a signal's
//! channels s times the products P(k) = kron(µ_{k+t_n}, …, µ_{k+t_1}) of
//! scheduling entries at several times. When those products are linearly
//! dependent over the data (§4.8.1's scheduling [1, ρ, ½ sin(2πk/100) ρ,
//! ½ cos(2πk/100) ρ]: sines and cosines at neighbouring times span fewer
//! functions than their products count, and its 422 rows have rank 242),
//! P(k) = M R(k) with M (m^n × d) orthonormal and d < m^n, and the run's
//! rows are (M ⊗ I) kron(R(k), s_{k+t}). The whole regressor is then
//! Φ = T Φ_r with T orthonormal (block diagonal over runs), and
//!
//! ```text
//! Θ = Θ_r Tᵀ,   Θ_r = Y Φ_rᵀ (Φ_r Φ_rᵀ + λI)⁻¹
//! ```
//!
//! exactly: ‖Θ‖² = ‖Θ T‖² + ‖Θ (I − T Tᵀ)‖², the second term only adds to
//! the penalty, and Φ's null directions carry no fit. The hat matrix, so
//! GCV, is that of Φ_r (Ñ − q_r + λ tr (G_r + λI)⁻¹ for the primal
//! function). This holds for every penalty invariant under an orthonormal
//! change of basis (Tikhonov, TSVD, minimum norm), not for ℓ1.
//!
//! The Gram of Φ_r costs q_r²·Ñ instead of q²·Ñ (3× fewer flops on §4.8.1)
//! and its solve is q_r-sized. M is found step by step, one time at a
//! time: R_i = V_iᵀ kron(µ_{k+t_i}, R_{i−1}(k)), V_i the eigenvectors of
//! that candidate set's Gram above the rank tolerance (found by a pivoted
//! Cholesky first; a full-rank step keeps V_i = I without an
//! eigendecomposition). Only dependencies at rounding level are dropped
//! (the tolerance of the primal solve's own rank test), so a regressor
//! whose scheduling products are independent is left as it is.

use super::primal::{gram_by_blocks, PrimalLayout, Segment};
use super::KernelData;
use crate::error::Result;
use crate::linalg::mul_seq;
use faer::{Accum, Mat, MatMut, MatRef, Par};
use rayon::prelude::*;
use std::ops::Range;

/// The largest candidate set (m·d products) a step tests for dependence;
/// a larger one is kept whole (its Gram would cost more than it saves).
const MOST_CANDIDATES: usize = 1024;

/// Columns per chunk of [`Reduction::block_into`]: wide enough that the
/// products' small GEMMs are not call overhead.
const CHUNK: usize = 256;

/// Columns per block while a step's candidate Gram is summed.
pub const FIND_BLOCK: usize = 4096;

/// One list of scheduling times and the orthonormal basis of its products.
#[derive(Clone, Debug)]
struct Family {
    times: Vec<usize>,
    /// V_i per time (m·d_{i−1} × d_i), `None` for a step kept whole.
    steps: Vec<Option<Mat<f64>>>,
    /// M = Π (I_m ⊗ ·) V_i: products (m^n) × reduced products (d).
    basis: Mat<f64>,
}

impl Family {
    /// The candidate products of step `upto` at columns first..first + cols:
    /// kron(µ_{k+t_i}, R_{i−1}(k)) with R after the steps before it (row
    /// index = scheduling index · d + reduced index); with `reduce_last`,
    /// R(k) = Vᵀ of them (the products the regressor is filled from). Built
    /// in `bufs`, which keep their storage from call to call: a chunk's
    /// chain had allocated and zeroed two matrices a step.
    fn chain<'b>(
        &self,
        data: &KernelData,
        first: usize,
        cols: usize,
        upto: usize,
        reduce_last: bool,
        bufs: &'b mut Chain,
    ) -> MatRef<'b, f64> {
        let m = data.m;
        let Chain { a, b } = bufs;
        let (mut cur, mut spare) = (a, b);
        // R_{−1} = 1: step 0's candidates are µ_{k+t_0} itself (1·µ exactly).
        let mut d = 0;
        for step in 0..=upto {
            let rows = m * d.max(1);
            spare.resize(rows * cols, 0.0);
            kron_into_buffer(data, first, self.times[step], (d > 0).then_some((&cur[..d * cols], d)), &mut spare[..rows * cols]);
            std::mem::swap(&mut cur, &mut spare);
            d = rows;
            if step == upto && !reduce_last {
                break;
            }
            if let Some(v) = &self.steps[step] {
                let width = v.ncols();
                spare.resize(width * cols, 0.0);
                faer::linalg::matmul::matmul(
                    MatMut::from_column_major_slice_mut(&mut spare[..width * cols], width, cols),
                    Accum::Replace,
                    v.transpose(),
                    MatRef::from_column_major_slice(&cur[..d * cols], d, cols),
                    1.0,
                    Par::Seq,
                );
                std::mem::swap(&mut cur, &mut spare);
                d = width;
            }
        }
        let cur: &'b Vec<f64> = cur;
        MatRef::from_column_major_slice(&cur[..d * cols], d, cols)
    }

    fn reduced(&self) -> usize {
        self.basis.ncols()
    }

    /// The products' basis for `times` over the columns `cols`.
    /// The family of `times` and the flops its search took (each tested
    /// step's candidate Gram, its lower triangle: cand²·columns).
    fn find(data: &KernelData, times: &[usize], cols: Range<usize>) -> Result<(Family, f64)> {
        let m = data.m;
        let mut fam = Family { times: times.to_vec(), steps: Vec::with_capacity(times.len()), basis: Mat::from_fn(1, 1, |_, _| 1.0) };
        let mut d = 1;
        let mut flops = 0.0;
        for i in 0..times.len() {
            let cand = m * d;
            let v = if cand > MOST_CANDIDATES {
                None
            } else {
                flops += (cand * cand * cols.len()) as f64;
                // The candidates' Gram, block by block: in parallel over
                // blocks on long records, summed in block order (the same
                // bits whatever the threads).
                let starts: Vec<usize> = cols.clone().step_by(FIND_BLOCK).collect();
                let lower = |first: &usize| {
                    let len = FIND_BLOCK.min(cols.end - first);
                    let mut s = Mat::<f64>::zeros(cand, cand);
                    with_chains(1, |chains| {
                        let c = fam.chain(data, *first, len, i, false, &mut chains[0]);
                        crate::linalg::lower_gram(s.as_mut(), Accum::Replace, c, 1.0, Par::Seq);
                    });
                    s
                };
                let parts: Vec<Mat<f64>> =
                    if starts.len() > 1 { starts.par_iter().map(lower).collect() } else { starts.iter().map(lower).collect() };
                let mut s = Mat::<f64>::zeros(cand, cand);
                for part in &parts {
                    s += part;
                }
                for j in 0..cand {
                    for r in 0..j {
                        s[(r, j)] = s[(j, r)];
                    }
                }
                independent_basis(s.as_ref(), cols.len())
            };
            let prev = &fam.basis;
            let width = v.as_ref().map_or(cand, |v| v.ncols());
            // M_i = (I_m ⊗ M_{i−1}) V_i: block row c of M_i is M_{i−1} times block row c of V_i.
            let mut next = Mat::<f64>::zeros(m * prev.nrows(), width);
            for c in 0..m {
                let dst = next.as_mut().subrows_mut(c * prev.nrows(), prev.nrows());
                match &v {
                    Some(v) => {
                        faer::linalg::matmul::matmul(dst, Accum::Replace, prev.as_ref(), v.as_ref().subrows(c * d, d), 1.0, Par::Seq)
                    }
                    None => dst.submatrix_mut(0, c * d, prev.nrows(), d).copy_from(prev),
                }
            }
            fam.basis = next;
            fam.steps.push(v);
            d = width;
        }
        Ok((fam, flops))
    }
}

/// Storage for [`Family::chain`]: the step's input and output, swapped
/// from step to step.
#[derive(Default)]
struct Chain {
    a: Vec<f64>,
    b: Vec<f64>,
}

thread_local! {
    /// Each worker's chains, one per family, kept from chunk to chunk and
    /// for the thread's life: at most two candidate sets of one search
    /// block ([`FIND_BLOCK`] columns) per family, about 2 MiB a thread on
    /// §4.8.1 at p = 3 (48 and 12 products).
    static CHAINS: std::cell::RefCell<Vec<Chain>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// `f` with `n` chains: the calling thread's own, or fresh ones where they
/// are in use further up its stack.
fn with_chains<T>(n: usize, f: impl FnOnce(&mut [Chain]) -> T) -> T {
    CHAINS.with(|cell| match cell.try_borrow_mut() {
        Ok(mut chains) => {
            if chains.len() < n {
                chains.resize_with(n, Chain::default);
            }
            f(&mut chains[..n])
        }
        Err(_) => f(&mut (0..n).map(|_| Chain::default()).collect::<Vec<_>>()),
    })
}

/// kron(µ_{k+t}, R(k)) for the columns k = first.. of `r` (d × cols,
/// column-major, and d; `None`: R = 1) into `out` (m·d × cols, row index =
/// scheduling index · d + row of R), column by column.
fn kron_into_buffer(data: &KernelData, first: usize, t: usize, r: Option<(&[f64], usize)>, out: &mut [f64]) {
    struct Pass<'a> {
        data: &'a KernelData,
        first: usize,
        t: usize,
        r: Option<(&'a [f64], usize)>,
        out: &'a mut [f64],
    }
    impl pulp::WithSimd for Pass<'_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) {
            let Pass { data, first, t, r, out } = self;
            let m = data.m;
            let mu = &data.mu[(first + t) * m..];
            match r {
                None => out.copy_from_slice(&mu[..out.len()]),
                Some((r, d)) => {
                    for ((dst, src), mu) in out.chunks_exact_mut(m * d).zip(r.chunks_exact(d)).zip(mu.chunks_exact(m)) {
                        for (block, &mc) in dst.chunks_exact_mut(d).zip(mu) {
                            for (x, &v) in block.iter_mut().zip(src) {
                                *x = mc * v;
                            }
                        }
                    }
                }
            }
        }
    }
    pulp::Arch::new().dispatch(Pass { data, first, t, r, out })
}

/// An orthonormal basis of the range of a PSD candidate Gram `s` over
/// `samples` columns, or `None` where it has full rank: its pivoted
/// Cholesky factor, stopped where every pivot left is at most
/// max(size, samples)·ε·max sᵢᵢ (the primal solve's rank tolerance), spans
/// the range; the Q of its QR is the basis.
fn independent_basis(s: MatRef<'_, f64>, samples: usize) -> Option<Mat<f64>> {
    let n = s.nrows();
    let max_diag = (0..n).map(|i| s[(i, i)]).fold(0.0, f64::max);
    if !(max_diag > 0.0) {
        return None;
    }
    let tol = (n.max(samples) as f64) * f64::EPSILON * max_diag;
    let (perm, l, _) = crate::solve::pivoted_cholesky(s, tol);
    let rank = l.ncols();
    if rank == n || rank == 0 {
        return None;
    }
    // Rows back in s's order: s ≈ F Fᵀ with F = P L.
    let mut f = Mat::<f64>::zeros(n, rank);
    for (i, &row) in perm.iter().enumerate() {
        for c in 0..rank {
            f[(row, c)] = l[(i, c)];
        }
    }
    Some(orthonormal_columns(f))
}

/// An orthonormal basis of the columns of `f` (full column rank) by
/// classical Gram–Schmidt run twice per column ("twice is enough":
/// orthogonal to rounding while cond(f)·ε < 1), on the calling thread.
fn orthonormal_columns(mut f: Mat<f64>) -> Mat<f64> {
    for c in 0..f.ncols() {
        for _ in 0..2 {
            let (done, mut rest) = f.as_mut().split_at_col_mut(c);
            let v = rest.as_mut().col_mut(0);
            let coeffs: Vec<f64> = (0..c).map(|p| done.as_ref().col(p).transpose() * v.as_ref()).collect();
            let v = v.try_as_col_major_mut().expect("a column of a matrix is contiguous").as_slice_mut();
            for (p, k) in coeffs.into_iter().enumerate() {
                // v − k·f_p entry by entry, in place (the product rounded,
                // then the sum: no fused multiply-add).
                let fp = done.as_ref().col(p).try_as_col_major().expect("a column of a matrix is contiguous").as_slice();
                for (x, &y) in v.iter_mut().zip(fp) {
                    *x += -k * y;
                }
            }
        }
        let norm = f.col(c).norm_l2();
        let mut v = f.col_mut(c);
        v *= faer::Scale(1.0 / norm);
    }
    f
}

/// Where one run sits in the full and in the reduced regressor.
#[derive(Clone, Copy, Debug)]
struct Span {
    full: usize,
    reduced: usize,
    dim: usize,
    /// Index into `families` of a reduced run.
    family: Option<usize>,
}

/// The reduction Φ = T Φ_r of one primal regressor (see the module
/// documentation), targets kept as they are.
#[derive(Clone, Debug)]
pub struct Reduction {
    families: Vec<Family>,
    spans: Vec<Span>,
    /// Rows of Φ_r (targets excluded).
    regressors: usize,
    /// Rows of the full regressor (targets excluded).
    full_regressors: usize,
    targets: usize,
}

impl Reduction {
    /// The exact dependencies among `layout`'s scheduling products over
    /// every column the layout can read (a superset of any columns a Gram
    /// sums: a dependence there holds on each subset); `None` where there
    /// are none (or no scheduling).
    pub fn find(data: &KernelData, layout: &PrimalLayout) -> Result<Option<Reduction>> {
        Ok(Self::find_counted(data, layout)?.0)
    }

    /// The most flops [`Self::find_counted`] can take on `layout` over
    /// `columns` samples with m scheduling signals: every step tested with
    /// no dependency found before it (m^i candidates at step i, up to the
    /// largest set a step tests).
    pub fn search_bound(m: usize, layout: &PrimalLayout, columns: usize) -> f64 {
        if m < 2 {
            return 0.0;
        }
        let mut seen: Vec<&[usize]> = Vec::new();
        let mut flops = 0.0;
        for seg in &layout.segments {
            if seg.times.len() < 2 || seen.contains(&seg.times.as_slice()) {
                continue;
            }
            seen.push(&seg.times);
            let mut cand = 1usize;
            for _ in &seg.times {
                cand = cand.saturating_mul(m);
                if cand <= MOST_CANDIDATES {
                    flops += (cand * cand) as f64 * columns as f64;
                }
            }
        }
        flops
    }

    /// [`Self::find`] and the flops the search took (what the planner
    /// prices it at: every tested step's candidate Gram, cand² per column).
    pub fn find_counted(data: &KernelData, layout: &PrimalLayout) -> Result<(Option<Reduction>, f64)> {
        let Some(last) = (data.n + 1).checked_sub(layout.span) else { return Ok((None, 0.0)) };
        if data.m < 2 || last < 2 {
            return Ok((None, 0.0));
        }
        let mut flops = 0.0;
        let mut families: Vec<Family> = Vec::new();
        let mut picks = Vec::with_capacity(layout.segments.len());
        for seg in &layout.segments {
            picks.push(if seg.times.len() < 2 {
                None
            } else {
                Some(match families.iter().position(|f| f.times == seg.times) {
                    Some(at) => at,
                    None => {
                        let (family, cost) = Family::find(data, &seg.times, 0..last)?;
                        flops += cost;
                        families.push(family);
                        families.len() - 1
                    }
                })
            });
        }
        Ok((Self::assemble(data.m, layout, families, &picks), flops))
    }

    /// The reduction of `layout` with each run's family as `picks` gives it
    /// (`None`: no family), a run reduced where its family has fewer
    /// reduced products than products; `None` where no run is.
    fn assemble(m: usize, layout: &PrimalLayout, families: Vec<Family>, picks: &[Option<usize>]) -> Option<Reduction> {
        let mut spans = Vec::with_capacity(layout.segments.len());
        let (mut full, mut reduced) = (0, 0);
        for (seg, pick) in layout.segments.iter().zip(picks) {
            let rows = seg.rows(m);
            let family = pick.filter(|&at| families[at].reduced() < families[at].basis.nrows());
            spans.push(Span { full, reduced, dim: seg.dim, family });
            full += rows;
            reduced += family.map_or(rows, |f| seg.dim * families[f].reduced());
        }
        if spans.iter().all(|s| s.family.is_none()) {
            return None;
        }
        let targets = layout.targets;
        Some(Reduction { families, spans, regressors: reduced - targets, full_regressors: full - targets, targets })
    }

    /// The reduction of another regressor of the same data (the state
    /// regressor Z0 of a regression's window) from this one's families: its
    /// runs whose scheduling times have a reduced family here are reduced
    /// by it, the others kept whole. Valid on the columns this reduction
    /// was found over (the bases are exact there); `None` where no run of
    /// `layout` is reduced, or one has times with no family here.
    pub fn reuse(&self, data: &KernelData, layout: &PrimalLayout) -> Option<Reduction> {
        let picks = layout
            .segments
            .iter()
            .map(|seg| if seg.times.len() < 2 { Some(None) } else { self.families.iter().position(|f| f.times == seg.times).map(Some) })
            .collect::<Option<Vec<_>>>()?;
        Self::assemble(data.m, layout, self.families.clone(), &picks)
    }

    /// Rows of the reduced regressor Φ_r, targets excluded.
    pub fn regressors(&self) -> usize {
        self.regressors
    }

    /// Rows of the reduced regressor with its targets.
    pub fn rows(&self) -> usize {
        self.regressors + self.targets
    }

    /// The reduced regressor's columns from `first` on into `out` (all its
    /// rows, targets included), in parallel over chunks of columns.
    pub fn block_into(&self, data: &KernelData, layout: &PrimalLayout, first: usize, out: MatMut<'_, f64>) {
        out.par_col_chunks_mut(CHUNK).enumerate().for_each(|(chunk, part)| self.chunk_into(data, layout, first + chunk * CHUNK, part));
    }

    /// [`Reduction::block_into`] on the calling thread (for a caller that
    /// is itself one of several workers).
    pub fn block_into_seq(&self, data: &KernelData, layout: &PrimalLayout, first: usize, mut out: MatMut<'_, f64>) {
        let cols = out.ncols();
        for c in (0..cols).step_by(CHUNK) {
            self.chunk_into(data, layout, first + c, out.as_mut().subcols_mut(c, CHUNK.min(cols - c)));
        }
    }

    /// [`Reduction::block_into`]'s work on one chunk of columns, from `start`.
    fn chunk_into(&self, data: &KernelData, layout: &PrimalLayout, start: usize, mut part: MatMut<'_, f64>) {
        let cols = part.ncols();
        with_chains(self.families.len(), |chains| {
            let products: Vec<Option<MatRef<'_, f64>>> = self
                .families
                .iter()
                .zip(chains.iter_mut())
                .enumerate()
                .map(|(f, (fam, chain))| {
                    self.spans.iter().any(|s| s.family == Some(f)).then(|| fam.chain(data, start, cols, fam.times.len() - 1, true, chain))
                })
                .collect();
            for (seg, span) in layout.segments.iter().zip(&self.spans) {
                match span.family {
                    None => {
                        for j in 0..cols {
                            let col =
                                part.as_mut().col_mut(j).try_as_col_major_mut().expect("a column of a matrix is contiguous").as_slice_mut();
                            seg.fill(data, start + j, &mut col[span.reduced..]);
                        }
                    }
                    Some(f) => {
                        let r = products[f].expect("products of every family in use");
                        fill_reduced(seg, data, r, start, span.reduced, part.as_mut());
                    }
                }
            }
        });
    }

    /// The Gram matrix of [Φ_r; Y] over the columns `cols` (the CPU f64
    /// reference of [`super::KernelBackend::primal_gram_reduced`]).
    pub fn gram_cpu(&self, data: &KernelData, layout: &PrimalLayout, cols: Range<usize>) -> Result<Mat<f64>> {
        layout.check(data, &cols)?;
        Ok(gram_by_blocks(self.rows(), cols, |first, blk| self.block_into(data, layout, first, blk)))
    }

    /// The reduced Gram Tᵀ G T of the full one (q + l square, targets
    /// included), for a backend that builds only full Grams.
    pub fn project(&self, g: MatRef<'_, f64>) -> Mat<f64> {
        let half = self.on_reduced(g);
        self.on_reduced(half.transpose()).transpose().to_owned()
    }

    /// W·T (`w`: rows × the full regressor's rows, targets included): the
    /// coefficients of a product W·Φ on the reduced regressor's rows, W·Φ
    /// = (W·T)·Φ_r.
    pub fn on_reduced(&self, w: MatRef<'_, f64>) -> Mat<f64> {
        self.map_columns(w, true, true)
    }

    /// Θ = Θ_r Tᵀ: the reduced regression's coefficients (outputs × q_r) on
    /// the full regressor's rows (outputs × q).
    pub fn expand(&self, theta: MatRef<'_, f64>) -> Mat<f64> {
        self.map_columns(theta, false, false)
    }

    /// A·T (`to_reduced`: `a` has the full regressor's columns) or A·Tᵀ
    /// (`a` has the reduced one's), run by run: a kept run's columns are
    /// copied, a reduced run's, channel by channel, multiplied by its basis
    /// M (products × reduced products) or Mᵀ. The targets' columns are in
    /// both or in neither (`with_targets`).
    fn map_columns(&self, a: MatRef<'_, f64>, to_reduced: bool, with_targets: bool) -> Mat<f64> {
        let targets = if with_targets { self.targets } else { 0 };
        let (full_total, reduced_total) = (self.full_regressors + targets, self.regressors + targets);
        let mut out = Mat::<f64>::zeros(a.nrows(), if to_reduced { reduced_total } else { full_total });
        for (i, span) in self.spans.iter().enumerate() {
            if span.full >= full_total {
                break;
            }
            let (src, dst) = if to_reduced { (span.full, span.reduced) } else { (span.reduced, span.full) };
            match span.family {
                None => {
                    let width = self.spans.get(i + 1).map_or(full_total, |s| s.full).min(full_total) - span.full;
                    out.as_mut().subcols_mut(dst, width).copy_from(a.subcols(src, width));
                }
                Some(f) => {
                    let basis = &self.families[f].basis;
                    let (m, width) = if to_reduced { (basis.as_ref(), basis.nrows()) } else { (basis.transpose(), basis.ncols()) };
                    for ch in 0..span.dim {
                        let x = Mat::from_fn(a.nrows(), width, |r, p| a[(r, src + ch + span.dim * p)]);
                        let y = mul_seq(x.as_ref(), m);
                        for b in 0..y.ncols() {
                            out.col_mut(dst + ch + span.dim * b).copy_from(y.col(b));
                        }
                    }
                }
            }
        }
        out
    }
}

/// A reduced run's rows kron(R(k), s_{k+t}) (row = channel + dim · reduced
/// product) at the chunk's columns, from row `offset` of `out`: compiled
/// for the machine's vector instructions (pulp's dispatch), the channels a
/// compile-time count for the usual one to four.
fn fill_reduced(seg: &Segment, data: &KernelData, r: MatRef<'_, f64>, start: usize, offset: usize, out: MatMut<'_, f64>) {
    struct Pass<'a> {
        seg: &'a Segment,
        data: &'a KernelData,
        r: MatRef<'a, f64>,
        start: usize,
        offset: usize,
        out: MatMut<'a, f64>,
    }
    impl pulp::WithSimd for Pass<'_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) {
            let Pass { seg, data, r, start, offset, out } = self;
            match seg.dim {
                1 => kron_into::<1>(seg, data, r, start, offset, out),
                2 => kron_into::<2>(seg, data, r, start, offset, out),
                3 => kron_into::<3>(seg, data, r, start, offset, out),
                4 => kron_into::<4>(seg, data, r, start, offset, out),
                _ => kron_into_any(seg, data, r, start, offset, out),
            }
        }
    }
    pulp::Arch::new().dispatch(Pass { seg, data, r, start, offset, out })
}

#[inline(always)]
fn kron_into<const D: usize>(seg: &Segment, data: &KernelData, r: MatRef<'_, f64>, start: usize, offset: usize, mut out: MatMut<'_, f64>) {
    let d = r.nrows();
    for j in 0..out.ncols() {
        let s: [f64; D] = seg.signal(data, start + j).try_into().expect("a run's channels");
        let rj = r.col(j).try_as_col_major().expect("a column of a matrix is contiguous").as_slice();
        let col = out.as_mut().col_mut(j).try_as_col_major_mut().expect("a column of a matrix is contiguous").as_slice_mut();
        for (dst, &rb) in col[offset..offset + D * d].chunks_exact_mut(D).zip(rj) {
            for c in 0..D {
                dst[c] = rb * s[c];
            }
        }
    }
}

#[inline(always)]
fn kron_into_any(seg: &Segment, data: &KernelData, r: MatRef<'_, f64>, start: usize, offset: usize, mut out: MatMut<'_, f64>) {
    let dim = seg.dim;
    for j in 0..out.ncols() {
        let s = seg.signal(data, start + j);
        let rj = r.col(j).try_as_col_major().expect("a column of a matrix is contiguous").as_slice();
        let col = out.as_mut().col_mut(j).try_as_col_major_mut().expect("a column of a matrix is contiguous").as_slice_mut();
        for (dst, &rb) in col[offset..offset + dim * r.nrows()].chunks_exact_mut(dim).zip(rj) {
            for (x, &sc) in dst.iter_mut().zip(s) {
                *x = rb * sc;
            }
        }
    }
}
