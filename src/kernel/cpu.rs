//! The CPU f64 reference backend: rayon over column tiles, symmetric
//! kernels computed once per pair and mirrored. This is the oracle every
//! other backend is tested against, so it favours plain clarity.

use super::{check_range, check_rows, KernelBackend, KernelData, KernelSpec};
use crate::error::{Error, Result};
use faer::{Mat, MatRef};
use rayon::prelude::*;
use std::ops::Range;

/// The f64 CPU backend.
#[derive(Clone, Copy, Debug, Default)]
pub struct CpuBackend;

/// Columns per parallel task of [`CpuBackend::apply`].
const TILE: usize = 64;

/// Most columns per parallel task of [`CpuBackend::gram_rows`].
const ROWS_CHUNK: usize = 1024;

/// Entries per parallel task of [`CpuBackend::gram_rows`] (fewer columns
/// per task for more rows).
const ROWS_TASK_ENTRIES: usize = 8192;

impl KernelBackend for CpuBackend {
    fn name(&self) -> String {
        "cpu-f64".into()
    }

    fn primal_gram_reduced(
        &self,
        data: &KernelData,
        layout: &super::PrimalLayout,
        reduction: &super::Reduction,
        cols: Range<usize>,
    ) -> Result<Mat<f64>> {
        reduction.gram_cpu(data, layout, cols)
    }

    fn gram(&self, data: &KernelData, spec: &KernelSpec, rows: Range<usize>, cols: Range<usize>) -> Result<Mat<f64>> {
        data.check(spec)?;
        check_range("rows", &rows, spec.size)?;
        check_range("columns", &cols, spec.size)?;
        let square = spec.is_symmetric() && rows == cols;
        let columns: Vec<Vec<f64>> = cols
            .clone()
            .into_par_iter()
            .map(|b| {
                // For a symmetric square block, only rows up to the diagonal.
                let end = if square { b + 1 } else { rows.end };
                (rows.start..end.max(rows.start)).map(|a| data.entry(spec, a, b)).collect()
            })
            .collect();
        let nr = rows.len();
        let mut out = Mat::zeros(nr, cols.len());
        for (jc, col) in columns.iter().enumerate() {
            for (ir, v) in col.iter().enumerate() {
                out[(ir, jc)] = *v;
                if square {
                    out[(jc, ir)] = *v;
                }
            }
        }
        Ok(out)
    }

    fn gram_rows(&self, data: &KernelData, spec: &KernelSpec, rows: &[usize], cols: Range<usize>) -> Result<Mat<f64>> {
        data.check(spec)?;
        check_range("columns", &cols, spec.size)?;
        check_rows(rows, spec.size)?;
        // Filled in place, a chunk of columns per task (a Vec per column
        // cost an allocation per entry for a single row).
        let mut out = Mat::zeros(rows.len(), cols.len());
        let chunk = (ROWS_TASK_ENTRIES / rows.len().max(1)).clamp(1, ROWS_CHUNK);
        out.par_col_chunks_mut(chunk).enumerate().for_each(|(c, mut block)| {
            let first = cols.start + c * chunk;
            for jb in 0..block.ncols() {
                for (i, &a) in rows.iter().enumerate() {
                    block[(i, jb)] = data.entry(spec, a, first + jb);
                }
            }
        });
        Ok(out)
    }

    fn apply(&self, data: &KernelData, spec: &KernelSpec, alpha: MatRef<'_, f64>) -> Result<Mat<f64>> {
        data.check(spec)?;
        let n = spec.size;
        if alpha.ncols() != n {
            return Err(Error::dims("kernel product: alpha", format!("{n} columns"), alpha.ncols()));
        }
        let tiles: Vec<Mat<f64>> = (0..n.div_ceil(TILE))
            .into_par_iter()
            .map(|t| {
                let cols = t * TILE..((t + 1) * TILE).min(n);
                let g = Mat::from_fn(n, cols.len(), |a, jb| data.entry(spec, a, cols.start + jb));
                alpha * &g
            })
            .collect();
        let mut out = Mat::zeros(alpha.nrows(), n);
        for (t, tile) in tiles.iter().enumerate() {
            out.as_mut().subcols_mut(t * TILE, tile.ncols()).copy_from(tile);
        }
        Ok(out)
    }
}
