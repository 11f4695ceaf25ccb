//! The primal (explicit Kronecker) regressors of the LPV methods as a row
//! table, and their Gram matrix Φ Φᵀ accumulated over blocks of samples.
//!
//! Row ρ of a window-w regressor (eq. 4.7c) at sample k is one signal entry
//! times a product of scheduling entries:
//!
//! ```text
//! Φ[ρ, k] = s_{k+t_ρ}[c_ρ] · Π_{(t, i) ∈ F_ρ} µ_{k+t}[i]
//! ```
//!
//! with s = u or y, channel c_ρ, time offset t_ρ and a list F_ρ of
//! (time offset, scheduling index) factors. The lag-j block of the u part is
//! kron(µ_{k+w−1}, …, kron(µ_{k+j+c_u}, u_{k+j})) (the latest time outermost,
//! c_u = 1 when B̃ is constant), the same for y with c_y, each with a factor
//! µ_{k+w} when C varies; the feed-through rows are u_{k+w} (or
//! kron(µ_{k+w}, u_{k+w}) for a varying D). A [`PrimalLayout`] can append the
//! regression's targets y_{k+w} as rows without factors, so that one Gram
//! matrix of the augmented regressor [Φ; Y] holds Φ Φᵀ, Φ Yᵀ and Y Yᵀ.
//!
//! The table is the one description both backends evaluate: the CPU below,
//! and `shaders/primal_gram.wgsl` entry by entry on the device. Each entry
//! costs |F_ρ| ≤ w + 1 multiplications, against the 2·q flops its Gram
//! column costs, so building Φ is a small part of the Gram's work.

use super::{FeedThrough, KernelData};
use crate::error::{Error, Result};
use faer::{Accum, Mat};
use rayon::prelude::*;
use std::ops::Range;

/// Where one signal part of one lag sits in a regressor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Block {
    /// First row.
    pub offset: usize,
    /// Rows.
    pub dim: usize,
}

/// The row table of one primal regressor (see the module documentation).
#[derive(Clone, Debug)]
pub struct PrimalLayout {
    /// Window w.
    pub window: usize,
    /// Regressor rows q (targets not included).
    pub regressors: usize,
    /// Target rows appended after the regressors (0 or l).
    pub targets: usize,
    /// Per row, `stride` u32: part (0 u, 1 y), channel, time offset, factor
    /// count, then (time offset, scheduling index) pairs.
    pub(crate) desc: Vec<u32>,
    /// u32 per row in `desc`: 4 + 2·(w + 1).
    pub(crate) stride: usize,
    /// `blocks[j] = (u block, y block)` of lag j.
    pub blocks: Vec<(Block, Block)>,
    /// The same rows as runs of one Kronecker product each, for the CPU's
    /// column fill (one multiplication per entry instead of one per factor).
    pub(super) segments: Vec<Segment>,
    /// Samples a column reads past k: w, or w + 1 with a term at time w.
    pub span: usize,
}

/// A run of rows kron(µ_{k+t_n}, …, kron(µ_{k+t_1}, s_{k+t})): `dim`
/// channels of signal `part` at time offset `t`, then one factor per entry
/// of `times` (innermost first).
#[derive(Clone, Debug)]
pub(super) struct Segment {
    pub(super) part: u8,
    pub(super) dim: usize,
    pub(super) t: usize,
    pub(super) times: Vec<usize>,
}

impl Segment {
    /// Rows of the run: its channels times m per factor.
    pub(super) fn rows(&self, m: usize) -> usize {
        self.dim * m.pow(self.times.len() as u32)
    }

    /// The signal's channels at column k.
    pub(super) fn signal<'d>(&self, data: &'d KernelData, k: usize) -> &'d [f64] {
        let t = k + self.t;
        if self.part == 0 {
            &data.u[t * data.r..t * data.r + self.dim]
        } else {
            &data.y[t * data.l..t * data.l + self.dim]
        }
    }

    /// The run's entries at column k into the head of `out`: the signal's
    /// channels, then each Kronecker factor expands the run in place (the
    /// highest scheduling index first, so nothing is read after it is
    /// overwritten). Returns the rows written.
    pub(super) fn fill(&self, data: &KernelData, k: usize, out: &mut [f64]) -> usize {
        let m = data.m;
        out[..self.dim].copy_from_slice(self.signal(data, k));
        let mut len = self.dim;
        for &tf in &self.times {
            let mu = &data.mu[(k + tf) * m..(k + tf + 1) * m];
            let run = &mut out[..len * m];
            for c in (1..m).rev() {
                let (head, tail) = run.split_at_mut(c * len);
                for (d, s) in tail[..len].iter_mut().zip(&head[..len]) {
                    *d = mu[c] * s;
                }
            }
            for v in &mut run[..len] {
                *v *= mu[0];
            }
            len *= m;
        }
        len
    }
}

/// What a regressor contains (the kernel-side structure of eq. C.1–C.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PrimalSpec {
    /// Window w.
    pub window: usize,
    /// The u part drops the factor at its own time (constant B̃).
    pub const_u: bool,
    /// The y part drops it (constant K).
    pub const_y: bool,
    /// A factor µ_{k+w} on every row (parameter-varying C).
    pub c_factor: bool,
    /// The feed-through rows.
    pub feedthrough: FeedThrough,
    /// Append the targets y_{k+w}.
    pub targets: bool,
}

/// Rows of the regressor `spec` for data of these dimensions (the "curse of
/// dimensionality" of Table 4.2), targets excluded; `None` on overflow.
pub fn primal_rows(r: usize, l: usize, m: usize, spec: &PrimalSpec) -> Option<usize> {
    let cf = usize::from(spec.c_factor);
    let mut q: usize = 0;
    for j in 0..spec.window {
        let fu = (spec.window - j - usize::from(spec.const_u)) + cf;
        let fy = (spec.window - j - usize::from(spec.const_y)) + cf;
        q = q.checked_add(r.checked_mul(m.checked_pow(fu as u32)?)?)?;
        q = q.checked_add(l.checked_mul(m.checked_pow(fy as u32)?)?)?;
    }
    q.checked_add(match spec.feedthrough {
        FeedThrough::None => 0,
        FeedThrough::Constant => r,
        FeedThrough::Varying => r.checked_mul(m)?,
    })
}

impl PrimalLayout {
    /// The row table of `spec` for `data`'s dimensions. Fails when the
    /// table itself would not fit `max_rows` rows.
    pub fn new(data: &KernelData, spec: &PrimalSpec, max_rows: usize) -> Result<Self> {
        let (r, l, m, w) = (data.r, data.l, data.m, spec.window);
        let q = primal_rows(r, l, m, spec).filter(|&q| q <= max_rows).ok_or_else(|| {
            Error::dims(
                "primal regressor",
                format!("at most {max_rows} rows"),
                primal_rows(r, l, m, spec).map_or("more than 2^64".into(), |q| q.to_string()),
            )
        })?;
        let stride = 4 + 2 * (w + 1);
        let total = q + if spec.targets { l } else { 0 };
        let mut desc = Vec::with_capacity(total * stride);
        let mut push = |part: u32, ch: usize, t: usize, factors: &[(usize, usize)]| {
            let start = desc.len();
            desc.extend_from_slice(&[part, ch as u32, t as u32, factors.len() as u32]);
            for &(tf, i) in factors {
                desc.extend_from_slice(&[tf as u32, i as u32]);
            }
            desc.resize(start + stride, 0);
        };
        let mut blocks = Vec::with_capacity(w);
        let mut segments = Vec::new();
        let mut offset = 0;
        let mut factors = Vec::with_capacity(w + 1);
        for j in 0..w {
            let mut pair = [Block { offset: 0, dim: 0 }; 2];
            for (part, (dim, konst)) in [(r, spec.const_u), (l, spec.const_y)].into_iter().enumerate() {
                // Times applied innermost first: j + c .. w − 1, then w for a varying C.
                let times: Vec<usize> = (j + usize::from(konst)..w).chain(spec.c_factor.then_some(w)).collect();
                let rows = dim * m.pow(times.len() as u32);
                for row in 0..rows {
                    let (ch, mut rem) = (row % dim, row / dim);
                    factors.clear();
                    for &t in &times {
                        factors.push((t, rem % m));
                        rem /= m;
                    }
                    push(part as u32, ch, j, &factors);
                }
                pair[part] = Block { offset, dim: rows };
                segments.push(Segment { part: part as u8, dim, t: j, times });
                offset += rows;
            }
            blocks.push((pair[0], pair[1]));
        }
        match spec.feedthrough {
            FeedThrough::None => {}
            FeedThrough::Constant => {
                (0..r).for_each(|c| push(0, c, w, &[]));
                segments.push(Segment { part: 0, dim: r, t: w, times: vec![] });
            }
            FeedThrough::Varying => {
                (0..r * m).for_each(|row| push(0, row % r, w, &[(w, row / r)]));
                segments.push(Segment { part: 0, dim: r, t: w, times: vec![w] });
            }
        }
        if spec.targets {
            (0..l).for_each(|c| push(1, c, w, &[]));
            segments.push(Segment { part: 1, dim: l, t: w, times: vec![] });
        }
        debug_assert_eq!(desc.len(), total * stride);
        let span = w + usize::from(spec.c_factor || spec.feedthrough != FeedThrough::None || spec.targets);
        Ok(PrimalLayout { window: w, regressors: q, targets: total - q, desc, stride, blocks, segments, span })
    }

    /// All rows, regressors and targets.
    pub fn rows(&self) -> usize {
        self.regressors + self.targets
    }

    /// Checks that columns `cols` read inside the data.
    pub fn check(&self, data: &KernelData, cols: &Range<usize>) -> Result<()> {
        if cols.start > cols.end || cols.end + self.span > data.n + 1 {
            return Err(Error::dims(
                "primal regressor columns",
                format!("k + {} ≤ N = {}", self.span, data.n),
                format!("{}..{}", cols.start, cols.end),
            ));
        }
        Ok(())
    }

    /// One entry Φ[row, k].
    #[inline]
    pub fn entry(&self, data: &KernelData, row: usize, k: usize) -> f64 {
        let d = &self.desc[row * self.stride..(row + 1) * self.stride];
        let t = k + d[2] as usize;
        let c = d[1] as usize;
        let mut v = if d[0] == 0 { data.u[t * data.r + c] } else { data.y[t * data.l + c] };
        for f in 0..d[3] as usize {
            let (tf, i) = (d[4 + 2 * f] as usize, d[5 + 2 * f] as usize);
            v *= data.mu[(k + tf) * data.m + i];
        }
        v
    }

    /// Column k of the regressor (all rows) into `out`, segment by segment:
    /// the signal's channels, then each Kronecker factor expands the run in
    /// place (the highest scheduling index first, so nothing is read after
    /// it is overwritten).
    pub fn fill_column(&self, data: &KernelData, k: usize, out: &mut [f64]) {
        let mut offset = 0;
        for seg in &self.segments {
            offset += seg.fill(data, k, &mut out[offset..]);
        }
        debug_assert_eq!(offset, self.rows());
    }

    /// The columns `cols` of the regressor (all rows, targets included), one
    /// column per sample, filled in parallel.
    pub fn block(&self, data: &KernelData, cols: Range<usize>) -> Result<Mat<f64>> {
        self.check(data, &cols)?;
        let mut out = Mat::zeros(self.rows(), cols.len());
        self.fill_block(data, cols.start, out.as_mut());
        Ok(out)
    }

    /// [`Self::block`] into `out` (rows × its column count, columns from
    /// `first` on), every entry written: the Gram's loop reuses one buffer
    /// for all its blocks instead of faulting in a fresh one per block. The
    /// caller has checked the columns.
    fn fill_block(&self, data: &KernelData, first: usize, out: faer::MatMut<'_, f64>) {
        if self.rows() == 0 {
            return;
        }
        const CHUNK: usize = 64;
        out.par_col_chunks_mut(CHUNK).enumerate().for_each(|(chunk, mut part)| {
            for j in 0..part.ncols() {
                let col = part.as_mut().col_mut(j).try_as_col_major_mut().expect("a column of a matrix is contiguous").as_slice_mut();
                self.fill_column(data, first + chunk * CHUNK + j, col);
            }
        });
    }
}

/// Sample columns per block of the CPU Gram: a block of the augmented
/// regressor is kept near 8 MiB, so it stays in cache-friendly sizes while
/// the GEMM still runs at full speed (blocks of ≥ 256 columns).
pub fn block_columns(rows: usize) -> usize {
    ((1usize << 20) / rows.max(1)).clamp(256, 16384)
}

/// Partial Grams [`gram_by_blocks`] may hold at once beside the sum.
const MOST_GRAM_GROUPS: usize = 16;

/// Bytes the partial Grams of [`gram_by_blocks`] may take together; a
/// Gram larger than half of it is summed whole, by faer's parallel GEMM.
const GRAM_GROUPS_BYTES: usize = 64 << 20;

/// A grouped block is this share of [`block_columns`]'s (0.5 MiB), so the
/// GEMM reads it back from the cache its fill wrote it to.
const GROUPED_BLOCK_SHARE: usize = 16;

/// Sample columns per block where the CPU Gram sums in groups.
fn grouped_step(rows: usize) -> usize {
    (block_columns(rows) / GROUPED_BLOCK_SHARE).max(256)
}

/// How many groups the CPU Gram sums `columns` samples of a Gram of `rows`
/// rows in: 1 (one sum, faer's GEMM in parallel) where they fit one block
/// of [`block_columns`] or the Gram is over 32 MiB; else up to 16, with at
/// most 64 MiB of partial Grams. It depends on the problem alone, not on
/// the threads, so neither do the Gram's bits.
pub fn gram_groups(rows: usize, columns: usize) -> usize {
    let gram = rows * rows * std::mem::size_of::<f64>();
    if columns <= block_columns(rows) || 2 * gram > GRAM_GROUPS_BYTES {
        return 1;
    }
    let blocks = columns.div_ceil(grouped_step(rows));
    (GRAM_GROUPS_BYTES / gram).clamp(2, MOST_GRAM_GROUPS).min(blocks)
}

/// The bytes the CPU Gram holds beside the Gram while it sums `columns`
/// samples of a Gram of `rows` rows: one block of the regressor, or, summed
/// in groups ([`gram_groups`]), the partial Grams and one (smaller) block
/// per worker thread.
pub fn gram_scratch_bytes(rows: usize, columns: usize) -> u64 {
    let f64s = |n: usize| 8u64.saturating_mul(n as u64);
    let step = block_columns(rows);
    let groups = gram_groups(rows, columns);
    if groups == 1 {
        return f64s(rows).saturating_mul(step.min(columns) as u64);
    }
    let block = f64s(rows).saturating_mul(grouped_step(rows) as u64);
    let workers = rayon::current_num_threads().min(groups) as u64;
    f64s(rows * rows).saturating_mul(groups as u64).saturating_add(block.saturating_mul(workers))
}

/// Adds the lower triangle of B Bᵀ to `g` for the block B of columns
/// `range` that `fill` writes into the front of `buffer`.
fn add_block(g: &mut Mat<f64>, buffer: &mut Mat<f64>, range: Range<usize>, fill: &impl Fn(usize, faer::MatMut<'_, f64>), par: faer::Par) {
    let mut blk = buffer.as_mut().subcols_mut(0, range.len());
    fill(range.start, blk.as_mut());
    crate::linalg::lower_gram(g.as_mut(), Accum::Add, blk.as_ref(), 1.0, par);
}

/// The f64 reference of [`super::KernelBackend::primal_gram`]: Φ Φᵀ over
/// the columns `cols` of the regressor `layout` (targets included), summed
/// block by block with the lower triangle of a GEMM, then mirrored. The
/// regressor is never stored whole: peak memory is the Gram plus one block.
pub fn primal_gram_cpu(data: &KernelData, layout: &PrimalLayout, cols: Range<usize>) -> Result<Mat<f64>> {
    layout.check(data, &cols)?;
    Ok(gram_by_blocks(layout.rows(), cols, |first, blk| layout.fill_block(data, first, blk)))
}

/// Σ over blocks of columns of blk·blkᵀ (rows × rows), each block written
/// in full by `fill(first column, block)` into one reused buffer, summed
/// with the lower triangle of a GEMM, then mirrored.
pub(super) fn gram_by_blocks(rows: usize, cols: Range<usize>, fill: impl Fn(usize, faer::MatMut<'_, f64>) + Sync) -> Mat<f64> {
    let mut g = Mat::<f64>::zeros(rows, rows);
    if rows == 0 {
        return g;
    }
    let step = block_columns(rows);
    let groups = gram_groups(rows, cols.len());
    if groups > 1 {
        // Long records: the blocks in a fixed number of contiguous groups,
        // each summed in order on one worker (its own fill buffer, a
        // one-thread GEMM into its own partial Gram), the partials then
        // added in group order: the same bits whatever the threads, and no
        // fork and join inside every block's GEMM.
        let step = grouped_step(rows);
        let blocks = cols.len().div_ceil(step);
        let per = blocks.div_ceil(groups);
        let partials: Vec<Mat<f64>> = (0..groups)
            .into_par_iter()
            .map_init(
                || Mat::<f64>::zeros(rows, step),
                |buffer, grp| {
                    let mut part = Mat::<f64>::zeros(rows, rows);
                    for b in grp * per..((grp + 1) * per).min(blocks) {
                        let start = cols.start + b * step;
                        add_block(&mut part, buffer, start..(start + step).min(cols.end), &fill, faer::Par::Seq);
                    }
                    part
                },
            )
            .collect();
        for part in &partials {
            g += part;
        }
    } else {
        let par = faer::get_global_parallelism();
        // One buffer for every block, written over in full each time (a fresh
        // 8 MiB block per step was a page fault per 4 KiB, 13 % of an N = 10⁶
        // identification's time, measured with perf).
        let mut buffer = Mat::<f64>::zeros(rows, step.min(cols.len()));
        let mut start = cols.start;
        while start < cols.end {
            let end = (start + step).min(cols.end);
            add_block(&mut g, &mut buffer, start..end, &fill, par);
            start = end;
        }
    }
    for j in 0..rows {
        for i in 0..j {
            g[(i, j)] = g[(j, i)];
        }
    }
    g
}
