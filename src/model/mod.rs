//! The identified model: [`LpvModel`] (m local models and a [`Structure`]
//! saying which of B, C, D, K vary with the scheduling), its JSON schema
//! `lpvsid-model-1`, noise-free simulation, one-step-ahead prediction, the
//! frozen-scheduling LTI model, eigenvalues and frequency responses.
//!
//! Model (thesis eq. 3.1 / 4.1 in innovation form):
//!
//! ```text
//! x_{k+1} = Σ_i mu_k^(i) (A_i x_k + B_i u_k + K_i e_k)
//! y_k     = Σ_i mu_k^(i) (C_i x_k + D_i u_k) + e_k
//! ```
//!
//! A matrix that does not vary is stored once and taken outside the sum.
//! With m = 1 the model is LTI and the scheduling is taken as mu ≡ 1.

mod export;
mod json;
mod lti;
mod provenance;
mod simulate;

#[cfg(feature = "nalgebra")]
pub use export::NalgebraParts;
pub use lti::LtiModel;
pub use provenance::{BasisQuality, PeriodicReport, Provenance, RefineReport, SolveRecord};
pub use simulate::InitialStateEstimate;

use crate::error::{Error, Result};
use faer::{c64, Mat};
use serde::{Deserialize, Serialize};

/// The largest eigenvalue modulus of a square matrix.
pub fn spectral_radius(a: faer::MatRef<'_, f64>) -> Result<f64> {
    Ok(crate::linalg::eigenvalues(a)?.iter().map(|e| e.norm()).fold(0.0, f64::max))
}

/// Whether a matrix of the model depends on the scheduling.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Dependence {
    /// One matrix, outside the scheduling sum.
    Constant,
    /// m local matrices, combined with the scheduling.
    Varying,
}

impl Dependence {
    /// Whether the matrix varies with the scheduling.
    pub fn varies(self) -> bool {
        self == Dependence::Varying
    }
}

/// Which of A, B, C, D, K vary with the scheduling: one type for every
/// method and for the realisation. A varies in every LPV model of
/// chapter 4 (appendix C's table); the periodic methods also take a
/// constant A (§3.9).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Structure {
    /// State matrix A (varying unless said otherwise, as in files written
    /// before A could be constant).
    #[serde(default = "varying")]
    pub a: Dependence,
    /// Input matrix B.
    pub b: Dependence,
    /// Output matrix C.
    pub c: Dependence,
    /// Feed-through D.
    pub d: Dependence,
    /// Innovation gain K.
    pub k: Dependence,
}

fn varying() -> Dependence {
    Dependence::Varying
}

impl Structure {
    /// Every matrix but A constant (what an LTI model has, m = 1).
    pub const CONSTANT: Structure = Structure {
        a: Dependence::Varying,
        b: Dependence::Constant,
        c: Dependence::Constant,
        d: Dependence::Constant,
        k: Dependence::Constant,
    };
    /// The chapter-4 default (eq. 4.1): A, B, K parameter-varying, C, D constant.
    pub const CHAPTER4: Structure = Structure {
        a: Dependence::Varying,
        b: Dependence::Varying,
        c: Dependence::Constant,
        d: Dependence::Constant,
        k: Dependence::Varying,
    };
}

impl Structure {
    /// The structures of appendix C's table (B, K, C, D): (pv, pv, c, c) eq.
    /// 4.1; (pv, c, pv, pv) eq. 4.18; (pv, pv, pv, pv) eq. 4.20/4.21; and
    /// (c, c or pv, c, c), the bilinear rows of eq. 4.22 (usable with any
    /// scheduling); and (pv, c, c, c), B varying with K constant and a
    /// constant output equation: the general kernel of eq. C.1 with
    /// Const_B = 0, Const_K = 1 and no output-equation factor, a
    /// combination the table's rows leave out but its kernels cover.
    pub const TABLE: [Structure; 6] = [
        Structure::CHAPTER4,
        Structure {
            a: Dependence::Varying,
            b: Dependence::Varying,
            c: Dependence::Varying,
            d: Dependence::Varying,
            k: Dependence::Constant,
        },
        Structure {
            a: Dependence::Varying,
            b: Dependence::Varying,
            c: Dependence::Varying,
            d: Dependence::Varying,
            k: Dependence::Varying,
        },
        Structure::CONSTANT,
        Structure {
            a: Dependence::Varying,
            b: Dependence::Constant,
            c: Dependence::Constant,
            d: Dependence::Constant,
            k: Dependence::Varying,
        },
        Structure {
            a: Dependence::Varying,
            b: Dependence::Varying,
            c: Dependence::Constant,
            d: Dependence::Constant,
            k: Dependence::Constant,
        },
    ];

    /// The default structure of the bilinear model (eq. 4.22): B, K, C, D constant.
    pub const BILINEAR: Structure = Structure::CONSTANT;

    /// Parses `B=pv,C=const,D=const,K=pv` (any subset, keys A, B, C, D, K,
    /// values `pv` or `const`), starting from `base` for the keys not given.
    pub fn parse(s: &str, base: Structure) -> crate::Result<Structure> {
        let mut out = base;
        let mut seen = Vec::new();
        let bad = |why: String| Error::param("structure", format!("'{s}': {why} (expected e.g. B=pv,C=const,D=const,K=pv)"));
        for item in s.split(',').map(str::trim).filter(|t| !t.is_empty()) {
            let (key, value) = item.split_once('=').ok_or_else(|| bad(format!("'{item}' is not KEY=VALUE")))?;
            let dep = match value.trim() {
                "pv" => Dependence::Varying,
                "const" => Dependence::Constant,
                other => return Err(bad(format!("value '{other}' for {key}: use pv or const"))),
            };
            let key = key.trim();
            if seen.contains(&key.to_string()) {
                return Err(bad(format!("{key} given twice")));
            }
            seen.push(key.to_string());
            match key {
                "B" => out.b = dep,
                "C" => out.c = dep,
                "D" => out.d = dep,
                "K" => out.k = dep,
                "A" => out.a = dep,
                other => return Err(bad(format!("unknown matrix '{other}'"))),
            }
        }
        Ok(out)
    }

    /// Checks the structure against appendix C's table.
    pub fn check_table(&self) -> crate::Result<()> {
        if Structure::TABLE.contains(self) {
            return Ok(());
        }
        let why = if self.a == Dependence::Constant {
            "a constant A is a periodic-scheduling structure (§3.9); the LPV methods of chapter 4 vary A".to_string()
        } else if self.c != self.d {
            "C and D vary together or not at all (eq. 4.18 / 4.20)".to_string()
        } else if self.c == Dependence::Varying && self.b == Dependence::Constant {
            "a parameter-varying output equation needs a parameter-varying B".to_string()
        } else {
            "this combination has no predictor form in the thesis".to_string()
        };
        Err(Error::UnsupportedStructure {
            structure: self.to_string(),
            allowed: Structure::TABLE.iter().map(|s| s.to_string()).collect::<Vec<_>>().join("; "),
            why,
        })
    }
}

impl std::fmt::Display for Structure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = |d: Dependence| if d == Dependence::Varying { "pv" } else { "const" };
        // A is named only when constant: the structures of chapter 4 read
        // as they always have.
        if self.a == Dependence::Constant {
            write!(f, "A=const,")?;
        }
        write!(f, "B={},C={},D={},K={}", v(self.b), v(self.c), v(self.d), v(self.k))
    }
}

/// An LPV (or, with m = 1, LTI) state-space model in innovation form.
#[derive(Clone, Debug, PartialEq)]
pub struct LpvModel {
    a: Vec<Mat<f64>>,
    b: Vec<Mat<f64>>,
    c: Vec<Mat<f64>>,
    d: Vec<Mat<f64>>,
    k: Vec<Mat<f64>>,
    /// Sample time in seconds, if known.
    pub sample_time: Option<f64>,
    /// What produced the model (`None` for a model built by hand or a
    /// case's true system).
    pub method: Option<Provenance>,
    /// The singular values the order was chosen from (empty for a model
    /// that was not identified).
    pub singular_values: Vec<f64>,
    offsets: Option<Offsets>,
}

/// The operating point a model works around: it maps u − u₀ to y − y₀
/// (`identify --offsets estimate` takes the data's means). Simulation,
/// prediction and validation subtract u₀ (and y₀ from measured outputs)
/// and add y₀ to what they return.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Offsets {
    /// u₀, one per input.
    pub u: Vec<f64>,
    /// y₀, one per output.
    pub y: Vec<f64>,
}

fn check_list(name: &str, list: &[Mat<f64>], m: usize, rows: usize, cols: usize) -> Result<()> {
    if list.len() != 1 && list.len() != m {
        return Err(Error::ModelFormat(format!("{name}: a list of 1 (constant) or m = {m} (varying) matrices, found {}", list.len())));
    }
    for (i, x) in list.iter().enumerate() {
        if x.nrows() != rows || x.ncols() != cols {
            return Err(Error::ModelFormat(format!("{name}[{i}] is {}×{}, expected {rows}×{cols}", x.nrows(), x.ncols())));
        }
        for r in 0..rows {
            for c in 0..cols {
                if !x[(r, c)].is_finite() {
                    return Err(Error::ModelFormat(format!("{name}[{i}] has a non-finite entry at ({r}, {c})")));
                }
            }
        }
    }
    Ok(())
}

impl LpvModel {
    /// A model from its local matrices. `a` holds m matrices n×n; each of
    /// `b` (n×r), `c` (l×n), `d` (l×r), `k` (n×l) holds 1 (constant) or m
    /// (varying) matrices. Shapes and finiteness are checked.
    pub fn new(a: Vec<Mat<f64>>, b: Vec<Mat<f64>>, c: Vec<Mat<f64>>, d: Vec<Mat<f64>>, k: Vec<Mat<f64>>) -> Result<Self> {
        let m = a.len();
        if m == 0 {
            return Err(Error::ModelFormat("A: at least one matrix is needed".into()));
        }
        let n = a[0].nrows();
        let r = b.first().map_or(0, |x| x.ncols());
        let l = c.first().map_or(0, |x| x.nrows());
        if l == 0 {
            return Err(Error::ModelFormat("C: the model needs at least one output".into()));
        }
        if a.iter().any(|x| x.nrows() != n || x.ncols() != n) {
            return Err(Error::ModelFormat(format!("A: every matrix must be {n}×{n}")));
        }
        check_list("A", &a, m, n, n)?;
        check_list("B", &b, m, n, r)?;
        check_list("C", &c, m, l, n)?;
        check_list("D", &d, m, l, r)?;
        check_list("K", &k, m, n, l)?;
        Ok(LpvModel { a, b, c, d, k, sample_time: None, method: None, singular_values: Vec::new(), offsets: None })
    }

    /// The operating point (u₀, y₀), if the model has one.
    pub fn offsets(&self) -> Option<&Offsets> {
        self.offsets.as_ref()
    }

    /// The same model around the operating point `offsets` (`None`: zero).
    /// Lengths (one per input, one per output) and finiteness are checked.
    pub fn with_offsets(mut self, offsets: Option<Offsets>) -> Result<Self> {
        if let Some(o) = &offsets {
            for (name, v, want) in [("u", &o.u, self.inputs()), ("y", &o.y, self.outputs())] {
                if v.len() != want {
                    return Err(Error::ModelFormat(format!("offsets.{name}: {} values, expected {want}", v.len())));
                }
                if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                    return Err(Error::ModelFormat(format!("offsets.{name} has a non-finite value {x}")));
                }
            }
        }
        self.offsets = offsets;
        Ok(self)
    }

    /// An LTI model (m = 1).
    pub fn lti(a: Mat<f64>, b: Mat<f64>, c: Mat<f64>, d: Mat<f64>, k: Mat<f64>) -> Result<Self> {
        LpvModel::new(vec![a], vec![b], vec![c], vec![d], vec![k])
    }

    /// State dimension n.
    pub fn order(&self) -> usize {
        self.a[0].nrows()
    }
    /// Number of inputs r.
    pub fn inputs(&self) -> usize {
        self.b[0].ncols()
    }
    /// Number of outputs l.
    pub fn outputs(&self) -> usize {
        self.c[0].nrows()
    }
    /// Number of scheduling signals m (1: LTI).
    pub fn scheduling(&self) -> usize {
        self.a.len()
    }
    /// Local state matrices A_1..A_m.
    pub fn a(&self) -> &[Mat<f64>] {
        &self.a
    }
    /// Input matrices (1 if constant, m if varying).
    pub fn b(&self) -> &[Mat<f64>] {
        &self.b
    }
    /// Output matrices (1 if constant, m if varying).
    pub fn c(&self) -> &[Mat<f64>] {
        &self.c
    }
    /// Feed-through matrices (1 if constant, m if varying).
    pub fn d(&self) -> &[Mat<f64>] {
        &self.d
    }
    /// Innovation gains (1 if constant, m if varying).
    pub fn k(&self) -> &[Mat<f64>] {
        &self.k
    }

    /// Which matrices vary with the scheduling. With m = 1 every matrix is
    /// constant.
    pub fn structure(&self) -> Structure {
        let dep = |list: &[Mat<f64>]| if list.len() > 1 { Dependence::Varying } else { Dependence::Constant };
        Structure { a: dep(&self.a), b: dep(&self.b), c: dep(&self.c), d: dep(&self.d), k: dep(&self.k) }
    }

    /// The LTI model obtained by freezing the scheduling at `mu` (length m):
    /// A(mu) = Σ_i mu^(i) A_i, and likewise for the varying matrices.
    pub fn frozen(&self, mu: &[f64]) -> Result<LtiModel> {
        let mu = self.scheduling_point(mu)?;
        Ok(LtiModel {
            a: combine(&self.a, &mu),
            b: combine(&self.b, &mu),
            c: combine(&self.c, &mu),
            d: combine(&self.d, &mu),
            k: combine(&self.k, &mu),
        })
    }

    /// Spectral radius of the transition over the scheduling points `mus`
    /// in order, A(µ_last) ⋯ A(µ_first): over one period of periodic
    /// scheduling, whether the model is stable along it (below 1) or grows.
    pub fn transition_radius(&self, mus: &[Vec<f64>]) -> Result<f64> {
        let n = self.order();
        let mut phi = Mat::<f64>::identity(n, n);
        for mu in mus {
            let mu = self.scheduling_point(mu)?;
            phi = combine(&self.a, &mu) * &phi;
        }
        spectral_radius(phi.as_ref())
    }

    /// Eigenvalues of each local matrix A_i.
    pub fn local_eigenvalues(&self) -> Result<Vec<Vec<c64>>> {
        self.a.iter().map(|a| crate::linalg::eigenvalues(a.as_ref())).collect()
    }

    fn scheduling_point(&self, mu: &[f64]) -> Result<Vec<f64>> {
        if self.scheduling() == 1 && mu.is_empty() {
            return Ok(vec![1.0]);
        }
        if mu.len() != self.scheduling() {
            return Err(Error::dims("frozen scheduling point", format!("{} values", self.scheduling()), mu.len()));
        }
        if let Some(v) = mu.iter().find(|v| !v.is_finite()) {
            return Err(Error::NonFinite { source_name: None, field: "frozen scheduling point".into(), sample: 0, line: None, value: *v });
        }
        Ok(mu.to_vec())
    }
}

/// Σ_i mu^(i) M_i for a varying list, the matrix itself for a constant one.
pub(crate) fn combine(list: &[Mat<f64>], mu: &[f64]) -> Mat<f64> {
    if list.len() == 1 {
        return list[0].clone();
    }
    Mat::from_fn(list[0].nrows(), list[0].ncols(), |i, j| list.iter().zip(mu).map(|(m, &w)| w * m[(i, j)]).sum())
}
