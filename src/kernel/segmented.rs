//! Several experiments behind one kernel. The regression columns of
//! several experiments are the union of each experiment's own windows:
//! column c = 0..Ñ of the kernels is the c-th window start that lies wholly
//! inside one experiment, in the joined record's order. [`Segmented`] wraps
//! any backend so that the algorithms keep asking for columns 0..Ñ: it maps
//! them to window starts in the joined record, asks the wrapped backend for
//! the rectangle that covers them, and keeps the columns that are windows.
//! A window that would span a joint is never used; the few the covering
//! rectangle computes besides (p + f − 1 per joint) are dropped.
//!
//! Every entry of a kept column reads only its own experiment's samples
//! (the window of column k reads k..k + p + f), so the kept entries are
//! exactly those of the experiments' own kernels, and the primal Gram is
//! the sum of the experiments' Gram matrices.

use super::{check_range, check_rows, KernelBackend, KernelData, KernelSpec, PrimalLayout};
use crate::error::Result;
use faer::{Mat, MatRef};
use std::ops::Range;

/// A backend whose columns are the windows of several experiments (see the
/// module documentation).
pub struct Segmented<'a> {
    inner: &'a dyn KernelBackend,
    ranges: Vec<Range<usize>>,
    /// The first column of each range, and Ñ at the end.
    offsets: Vec<usize>,
}

impl<'a> Segmented<'a> {
    /// Wraps `inner` for the window starts `ranges` (increasing, disjoint,
    /// as [`crate::data::Dataset::window_columns`] gives them).
    pub fn new(inner: &'a dyn KernelBackend, ranges: Vec<Range<usize>>) -> Self {
        let mut offsets = vec![0];
        for r in &ranges {
            offsets.push(offsets.last().copied().unwrap_or(0) + r.len());
        }
        Segmented { inner, ranges, offsets }
    }

    /// The number of columns Ñ: the sum of the experiments' own.
    pub fn columns(&self) -> usize {
        self.offsets.last().copied().unwrap_or(0)
    }

    /// The window start (in the joined record) of column `c`.
    pub fn start(&self, c: usize) -> usize {
        let i = self.offsets.partition_point(|&o| o <= c) - 1;
        self.ranges[i].start + (c - self.offsets[i])
    }

    /// The window starts of columns `cols`, split at the joints.
    pub fn pieces(&self, cols: Range<usize>) -> Vec<Range<usize>> {
        self.ranges
            .iter()
            .zip(&self.offsets)
            .filter_map(|(r, &o)| {
                let (lo, hi) = (cols.start.max(o), cols.end.min(o + r.len()));
                (lo < hi).then(|| r.start + lo - o..r.start + hi - o)
            })
            .collect()
    }

    /// The covering range of window starts of columns `cols`, and each
    /// column's place in it.
    fn covering(&self, cols: Range<usize>) -> (Range<usize>, Vec<usize>) {
        if cols.is_empty() {
            return (0..0, Vec::new());
        }
        let (lo, hi) = (self.start(cols.start), self.start(cols.end - 1) + 1);
        (lo..hi, cols.map(|c| self.start(c) - lo).collect())
    }

    /// The spec the wrapped backend sees: columns up to the last window start.
    fn inner_spec(&self, spec: &KernelSpec) -> KernelSpec {
        let size = self.ranges.last().map_or(0, |r| r.end);
        KernelSpec { size, ..*spec }
    }
}

fn pick(m: MatRef<'_, f64>, rows: Option<&[usize]>, cols: &[usize]) -> Mat<f64> {
    let nr = rows.map_or(m.nrows(), |r| r.len());
    Mat::from_fn(nr, cols.len(), |i, j| m[(rows.map_or(i, |r| r[i]), cols[j])])
}

impl KernelBackend for Segmented<'_> {
    fn name(&self) -> String {
        self.inner.name()
    }

    fn gram(&self, data: &KernelData, spec: &KernelSpec, rows: Range<usize>, cols: Range<usize>) -> Result<Mat<f64>> {
        check_range("rows", &rows, self.columns())?;
        check_range("columns", &cols, self.columns())?;
        let (rc, ri) = self.covering(rows);
        let (cc, ci) = self.covering(cols);
        let g = self.inner.gram(data, &self.inner_spec(spec), rc, cc)?;
        Ok(pick(g.as_ref(), Some(&ri), &ci))
    }

    fn gram_rows(&self, data: &KernelData, spec: &KernelSpec, rows: &[usize], cols: Range<usize>) -> Result<Mat<f64>> {
        check_rows(rows, self.columns())?;
        check_range("columns", &cols, self.columns())?;
        let starts: Vec<usize> = rows.iter().map(|&c| self.start(c)).collect();
        let (cc, ci) = self.covering(cols);
        let g = self.inner.gram_rows(data, &self.inner_spec(spec), &starts, cc)?;
        Ok(pick(g.as_ref(), None, &ci))
    }

    fn apply(&self, data: &KernelData, spec: &KernelSpec, alpha: MatRef<'_, f64>) -> Result<Mat<f64>> {
        let inner = self.inner_spec(spec);
        let nt = self.columns();
        if alpha.ncols() != nt {
            return Err(crate::error::Error::dims("kernel apply: coefficient columns", nt, alpha.ncols()));
        }
        // Zero coefficients on the windows that span a joint: they add nothing.
        let mut wide = Mat::zeros(alpha.nrows(), inner.size);
        let place: Vec<usize> = (0..nt).map(|c| self.start(c)).collect();
        for (c, &at) in place.iter().enumerate() {
            wide.col_mut(at).copy_from(alpha.col(c));
        }
        let out = self.inner.apply(data, &inner, wide.as_ref())?;
        Ok(pick(out.as_ref(), None, &place))
    }

    fn full(&self, data: &KernelData, spec: &KernelSpec) -> Result<Mat<f64>> {
        let place: Vec<usize> = (0..self.columns()).map(|c| self.start(c)).collect();
        let g = self.inner.full(data, &self.inner_spec(spec))?;
        Ok(pick(g.as_ref(), Some(&place), &place))
    }

    fn scheduling_products(&self, data: &KernelData, starts: &[usize], depth: usize) -> Result<Vec<Mat<f64>>> {
        self.inner.scheduling_products(data, starts, depth)
    }

    /// The sum of each experiment's Gram matrix over its own columns.
    fn primal_gram(&self, data: &KernelData, layout: &PrimalLayout, cols: Range<usize>) -> Result<Mat<f64>> {
        check_range("columns", &cols, self.columns())?;
        let mut pieces = self.pieces(cols).into_iter();
        let mut g = self.inner.primal_gram(data, layout, pieces.next().unwrap_or(0..0))?;
        for piece in pieces {
            g += self.inner.primal_gram(data, layout, piece)?;
        }
        Ok(g)
    }

    /// The sum of each experiment's reduced Gram over its own columns.
    fn primal_gram_reduced(
        &self,
        data: &KernelData,
        layout: &PrimalLayout,
        reduction: &super::Reduction,
        cols: Range<usize>,
    ) -> Result<Mat<f64>> {
        check_range("columns", &cols, self.columns())?;
        let mut pieces = self.pieces(cols).into_iter();
        let mut g = self.inner.primal_gram_reduced(data, layout, reduction, pieces.next().unwrap_or(0..0))?;
        for piece in pieces {
            g += self.inner.primal_gram_reduced(data, layout, reduction, piece)?;
        }
        Ok(g)
    }
}
