//! Model export for the tools users already have: a MATLAB `.mat` file and
//! a NumPy `.npz` archive in the PBSID toolbox's layout, and a Python
//! module that builds python-control state-space models.
//!
//! The toolbox lays an LPV model's local matrices side by side: A = [A_1 …
//! A_m] (n × n·m), B = [B_1 … B_m] (n × r·m), C = [C_1 … C_m] (l × n·m),
//! D = [D_1 … D_m] (l × r·m), K = [K_1 … K_m] (n × l·m), so that A(µ) =
//! A (µ ⊗ I_n). A matrix that does not vary is stored once (n × r for a
//! constant B). The files also hold `m` (the scheduling dimension), `Ts`
//! (the sample time, 0 when unknown) and `info`, a line saying all this.

use super::LpvModel;
use faer::Mat;

/// A 2-D array to export: (rows, cols, column-major values).
#[cfg(feature = "formats")]
type Block = (usize, usize, Vec<f64>);

/// One matrix list side by side: (rows, cols, column-major values).
#[cfg(feature = "formats")]
fn side_by_side(list: &[Mat<f64>]) -> Block {
    let (rows, cols) = (list[0].nrows(), list[0].ncols());
    let mut values = Vec::with_capacity(rows * cols * list.len());
    for x in list {
        for j in 0..cols {
            for i in 0..rows {
                values.push(x[(i, j)]);
            }
        }
    }
    (rows, cols * list.len(), values)
}

/// Column-major values as row-major.
#[cfg(feature = "formats")]
fn row_major(rows: usize, cols: usize, v: &[f64]) -> Vec<f64> {
    (0..rows * cols).map(|k| v[(k % cols) * rows + k / cols]).collect()
}

impl LpvModel {
    /// The export's description line.
    fn export_info(&self) -> String {
        format!(
            "lpvsid model: n = {}, r = {}, l = {}, m = {}; A = [A_1 ... A_m] (n x n*m), B, C, D, K likewise, a constant matrix stored once; x(k+1) = A (mu(k) kron x(k)) + B (mu(k) kron u(k)) + K (mu(k) kron e(k)), y(k) = C (mu(k) kron x(k)) + D (mu(k) kron u(k)) + e(k), with u and y the deviations from the operating point u0, y0",
            self.order(),
            self.inputs(),
            self.outputs(),
            self.scheduling()
        )
    }

    #[cfg(feature = "formats")]
    fn export_matrices(&self) -> Vec<(&'static str, Block)> {
        vec![
            ("A", side_by_side(self.a())),
            ("B", side_by_side(self.b())),
            ("C", side_by_side(self.c())),
            ("D", side_by_side(self.d())),
            ("K", side_by_side(self.k())),
            ("m", (1, 1, vec![self.scheduling() as f64])),
            ("Ts", (1, 1, vec![self.sample_time.unwrap_or(0.0)])),
            // The operating point (zeros for a model without one): the model
            // maps u − u0 to y − y0.
            ("u0", (self.inputs(), 1, self.offsets().map_or(vec![0.0; self.inputs()], |o| o.u.clone()))),
            ("y0", (self.outputs(), 1, self.offsets().map_or(vec![0.0; self.outputs()], |o| o.y.clone()))),
        ]
    }

    /// The model as a MATLAB level-5 `.mat` file in the PBSID toolbox's
    /// layout (module documentation), with an `info` line.
    #[cfg(feature = "formats")]
    pub fn to_mat(&self) -> Vec<u8> {
        use crate::data::mat::{write_mat, MatValue};
        let mut vars: Vec<(&str, MatValue)> = self
            .export_matrices()
            .into_iter()
            .map(|(name, (rows, cols, values))| (name, MatValue::Matrix { rows, cols, values }))
            .collect();
        vars.push(("info", MatValue::Text(self.export_info())));
        write_mat("MATLAB 5.0 MAT-file, written by lpvsid (an LPV state-space model)", &vars)
    }

    /// The model as a NumPy `.npz` archive with the same arrays as
    /// [`LpvModel::to_mat`], 2-D float64 each (the `info` line is the
    /// `.mat` file's and the module documentation's).
    #[cfg(feature = "formats")]
    pub fn to_npz(&self) -> crate::Result<Vec<u8>> {
        let arrays: Vec<(&str, Vec<usize>, Vec<f64>)> = self
            .export_matrices()
            .into_iter()
            .map(|(name, (rows, cols, values))| (name, vec![rows, cols], row_major(rows, cols, &values)))
            .collect();
        crate::data::npy::write_npz(&arrays)
    }

    /// A Python module that builds the model for python-control: the local
    /// matrices as lists and `frozen_statespace(mu)`, which returns
    /// `control.ss(A(µ), B(µ), C(µ), D(µ), dt)` at a frozen scheduling point
    /// (`dt = True` when the sample time is unknown), `frozen(mu)`, which
    /// returns the NumPy matrices (A, B, C, D), and `gain(mu)`, K(µ).
    pub fn to_python_control(&self) -> String {
        let lit = |list: &[Mat<f64>]| -> String {
            let mats: Vec<String> = list
                .iter()
                .map(|x| {
                    let rows: Vec<String> = (0..x.nrows())
                        .map(|i| format!("[{}]", (0..x.ncols()).map(|j| format!("{:?}", x[(i, j)])).collect::<Vec<_>>().join(", ")))
                        .collect();
                    format!("[{}]", rows.join(", "))
                })
                .collect();
            format!("[{}]", mats.join(",\n    "))
        };
        let dt = match self.sample_time {
            Some(t) => format!("{t:?}"),
            None => "True".to_string(),
        };
        let u0 = format!("{:?}", self.offsets().map_or(vec![0.0; self.inputs()], |o| o.u.clone()));
        let y0 = format!("{:?}", self.offsets().map_or(vec![0.0; self.outputs()], |o| o.y.clone()));
        format!(
            r#""""An LPV state-space model identified by lpvsid, for python-control.

{info}

frozen(mu) returns (A, B, C, D) at the scheduling point mu (a sequence of m
values; [1.0] for an LTI model), gain(mu) the innovation gain K there, and
frozen_statespace(mu) the control.StateSpace (A, B, C, D).
"""

import numpy as np

DT = {dt}
# The operating point: the model maps u - U0 to y - Y0.
U0 = {u0}
Y0 = {y0}
PARTS = {{
    "A": {a},
    "B": {b},
    "C": {c},
    "D": {d},
    "K": {k},
}}


def _combine(name, mu):
    mu = np.asarray(mu, dtype=float).ravel()
    parts = np.asarray(PARTS[name], dtype=float)
    return parts[0] if len(parts) == 1 else np.tensordot(mu, parts, axes=1)


def frozen(mu):
    return tuple(_combine(name, mu) for name in "ABCD")


def gain(mu):
    return _combine("K", mu)


def frozen_statespace(mu):
    import control

    a, b, c, d = frozen(mu)
    return control.ss(a, b, c, d, DT)
"#,
            info = self.export_info(),
            u0 = u0,
            y0 = y0,
            a = lit(self.a()),
            b = lit(self.b()),
            c = lit(self.c()),
            d = lit(self.d()),
            k = lit(self.k()),
        )
    }
}

/// A model's local matrices as nalgebra matrices.
#[derive(Clone, Debug, PartialEq)]
#[cfg(feature = "nalgebra")]
pub struct NalgebraParts {
    /// A_1 … A_m.
    pub a: Vec<nalgebra::DMatrix<f64>>,
    /// B_i (one when constant).
    pub b: Vec<nalgebra::DMatrix<f64>>,
    /// C_i.
    pub c: Vec<nalgebra::DMatrix<f64>>,
    /// D_i.
    pub d: Vec<nalgebra::DMatrix<f64>>,
    /// K_i.
    pub k: Vec<nalgebra::DMatrix<f64>>,
}

#[cfg(feature = "nalgebra")]
impl LpvModel {
    /// The local matrices as nalgebra `DMatrix`es (feature `nalgebra`).
    pub fn to_nalgebra(&self) -> NalgebraParts {
        let all = |list: &[Mat<f64>]| list.iter().map(|m| crate::data::to_nalgebra(m.as_ref())).collect();
        NalgebraParts { a: all(self.a()), b: all(self.b()), c: all(self.c()), d: all(self.d()), k: all(self.k()) }
    }
}
