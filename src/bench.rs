//! The `lpvsid bench` study: kernel LPV-PBSIDopt with Tikhonov + GCV on
//! Verdult's benchmark (§4.8.1, m = 4, r = 2, l = 3) over sample counts,
//! kernel routes (dense, low-rank) and backends, with flop estimates. It uses
//! the library as any user would; BENCHMARKS.md records its output.

use crate::cases::Verdult;
use crate::error::Result;
use crate::identify::{identify_with, LowRank, Method, Options, Order, Selection};
use crate::kernel::KernelBackend;
use crate::score::vaf;
use crate::solve::Regularisation;
use std::time::Instant;

/// One measured configuration.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BenchRow {
    /// Samples N.
    pub samples: usize,
    /// "dense" or "low-rank".
    pub route: String,
    /// Backend name.
    pub backend: String,
    /// Wall-clock seconds for identify (projection + realisation).
    pub seconds: f64,
    /// Estimated floating-point operations.
    pub flops: f64,
    /// Rank of the low-rank factor, if that route ran.
    pub rank: Option<usize>,
    /// Validation VAF per output.
    pub vaf: Vec<f64>,
}

/// Estimated flops of kernel LPV-PBSIDopt (window p, f = p, l = 3): kernel
/// entries cost 23p + 4 flops; the dense route builds Ñ²/2 entries and
/// tridiagonalises (4/3 Ñ³); the low-rank route builds M rows and factors
/// (2ÑM²); both apply f on-the-fly products of Ñ² entries.
pub fn flops(samples: usize, past: usize, rank: Option<usize>) -> f64 {
    let n = (samples + 1 - 2 * past) as f64;
    let entry = (23 * past + 4) as f64;
    let products = past as f64 * n * n * (entry + 6.0);
    match rank {
        None => n * n / 2.0 * entry + 4.0 / 3.0 * n * n * n + products,
        Some(m) => {
            let m = m as f64;
            m * n * entry + 2.0 * n * m * m + products
        }
    }
}

/// The kernel route of a bench run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Route {
    /// The dense Ñ×Ñ kernel (tridiagonal GCV).
    Dense,
    /// G = L Lᵀ to rounding level, then the O(Ñ·M²) spectral solve; the
    /// products α·ΣH stay O(Ñ²).
    LowRank,
    /// Row selection (§4.7) to rounding level: only M×Ñ kernel entries
    /// anywhere, including the products (regularisation of the selected
    /// least squares).
    Selected,
}

impl std::str::FromStr for Route {
    type Err = crate::Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "dense" => Ok(Route::Dense),
            "low-rank" => Ok(Route::LowRank),
            "selected" => Ok(Route::Selected),
            other => Err(crate::Error::option("--routes", format!("'{other}': expected dense, low-rank or selected"))),
        }
    }
}

/// Runs one configuration: data of `samples` samples (seed 1, 40 dB),
/// p = f = `past`, order 4, Tikhonov + GCV.
pub fn run(samples: usize, past: usize, route: Route, backend: &dyn KernelBackend) -> Result<BenchRow> {
    let exp = Verdult::builtin().generate(samples, Some(40.0), 1)?;
    let base = Options { order: Order::Fixed(4), regularisation: Regularisation::TikhonovGcv, ..Options::new(Method::LpvPbsidOpt, past, past) };
    let opts = match route {
        Route::Dense => Options { low_rank: LowRank::Off, ..base },
        Route::LowRank => Options { low_rank: LowRank::Always, ..base },
        Route::Selected => Options { selection: Selection::Tolerance(1e-10), ..base },
    };
    let t0 = Instant::now();
    let id = identify_with(&exp.train, &opts, backend)?;
    let seconds = t0.elapsed().as_secs_f64();
    let y_hat = id.model.simulate(&exp.validation, None)?;
    let report = &id.projection.reports()[0];
    let rank = report.low_rank.or(report.selected_rows);
    let flops = match route {
        Route::Dense => flops(samples, past, None),
        Route::LowRank => flops(samples, past, rank),
        Route::Selected => {
            // M rows of G and f·M rows of ΣH, and the Ñ×M least squares.
            let (n, m) = ((samples + 1 - 2 * past) as f64, rank.unwrap_or(0) as f64);
            (1.0 + past as f64) * m * n * (23 * past + 4) as f64 + 6.0 * n * m * m
        }
    };
    Ok(BenchRow {
        samples,
        route: match route { Route::Dense => "dense", Route::LowRank => "low-rank", Route::Selected => "selected" }.into(),
        backend: backend.name(),
        seconds,
        flops,
        rank,
        vaf: vaf(exp.validation.y(), y_hat.as_ref())?,
    })
}
