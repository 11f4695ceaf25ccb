//! Model export for the tools users already have: a MATLAB `.mat` file and
//! a NumPy `.npz` archive in the PBSID toolbox's layout, and a Python
//! module that builds python-control state-space models; and the `.mat`
//! file read back ([`LpvModel::from_mat`]), so a model that went through
//! MATLAB or Octave, or came from the toolbox, can be validated here.
//!
//! The toolbox lays an LPV model's local matrices side by side: A = [A_1 …
//! A_m] (n × n·m), B = [B_1 … B_m] (n × r·m), C = [C_1 … C_m] (l × n·m),
//! D = [D_1 … D_m] (l × r·m), K = [K_1 … K_m] (n × l·m), so that A(µ) =
//! A (µ ⊗ I_n). A matrix that does not vary is stored once (n × r for a
//! constant B). The files also hold `m` (the scheduling dimension), `r`
//! (the inputs, which tell a constant B from a varying one), `Ts` (the
//! sample time, 0 when unknown), `u0` and `y0` (the operating point, zeros
//! for none) and `info`, a line saying all this; the `.mat` file also
//! `provenance`, the model file's `method` and `singular_values` as JSON
//! text (ASCII, so MATLAB's UTF-16 chars hold it unchanged).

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

/// JSON text with every non-ASCII character written as a `\\uXXXX` escape
/// (a UTF-16 pair above U+FFFF): the same JSON value, in ASCII.
#[cfg(feature = "formats")]
fn ascii_json(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        if c.is_ascii() {
            out.push(c);
        } else {
            let mut units = [0u16; 2];
            for u in c.encode_utf16(&mut units) {
                out.push_str(&format!("\\u{u:04x}"));
            }
        }
    }
    out
}

/// A `.mat` file's variables, read as a model.
#[cfg(feature = "formats")]
struct MatModel<'a> {
    vars: &'a [crate::data::mat::MatVar],
    file: &'a str,
}

#[cfg(feature = "formats")]
impl MatModel<'_> {
    fn bad(&self, why: impl std::fmt::Display) -> crate::Error {
        crate::Error::ModelFormat(format!("{}: {why}", self.file))
    }

    /// A real 2-D double variable: (rows, cols, column-major values), or
    /// None when the file has no such variable.
    fn matrix(&self, name: &str) -> crate::Result<Option<(usize, usize, &[f64])>> {
        let Some(v) = self.vars.iter().find(|v| v.name == name) else { return Ok(None) };
        match (&v.values, v.dims.as_slice()) {
            (Ok(x), &[rows, cols]) => Ok(Some((rows, cols, x.as_slice()))),
            (Ok(_), dims) => Err(self.bad(format!("`{name}` has {} dimensions, expected a matrix", dims.len()))),
            (Err(what), _) => Err(self.bad(format!("`{name}` is {what}, expected a real double matrix"))),
        }
    }

    fn need(&self, name: &str) -> crate::Result<(usize, usize, &[f64])> {
        self.matrix(name)?.ok_or_else(|| {
            self.bad(format!("no variable `{name}`: a model file holds A, B, C, D and K in the toolbox's layout A = [A1 ... Am], and m"))
        })
    }

    /// A whole number ≥ 1 held as a 1 × 1 variable, if the file has it.
    fn count(&self, name: &str) -> crate::Result<Option<usize>> {
        match self.matrix(name)? {
            None => Ok(None),
            Some((1, 1, [v])) if *v >= 1.0 && v.fract() == 0.0 && *v < 1e9 => Ok(Some(*v as usize)),
            Some(_) => Err(self.bad(format!("`{name}` must be one whole number ≥ 1"))),
        }
    }

    /// `name`, rows × block or rows × block·m, as 1 or m matrices.
    fn blocks(&self, name: &str, rows: usize, block: usize, m: usize) -> crate::Result<Vec<Mat<f64>>> {
        let (r, c, v) = self.need(name)?;
        let parts = if c == block { 1 } else { m };
        if r != rows || c != block * parts {
            let expect =
                if m == 1 { format!("{rows}×{block}") } else { format!("{rows}×{block} (constant) or {rows}×{} (varying)", block * m) };
            return Err(self.bad(format!("`{name}` is {r}×{c}, expected {expect}")));
        }
        Ok((0..parts).map(|p| Mat::from_fn(rows, block, |i, j| v[(p * block + j) * rows + i])).collect())
    }

    /// The inputs r: the file's `r`, else the rows of `u0`, else the one
    /// count that fits both B and D.
    fn inputs(&self, n: usize, l: usize, m: usize) -> crate::Result<usize> {
        if let Some(r) = self.count("r")? {
            return Ok(r);
        }
        if let Some((rows, 1, _)) = self.matrix("u0")? {
            return Ok(rows);
        }
        // Without either the file is not lpvsid's; the toolbox keeps m blocks
        // of every matrix, so where both readings fit, B's m blocks win.
        let ((_, bc, _), (_, dc, _)) = (self.need("B")?, self.need("D")?);
        let fits = |r: usize| r > 0 && (bc == r || bc == r * m) && (dc == r || dc == r * m);
        [if bc % m == 0 { bc / m } else { 0 }, bc]
            .into_iter()
            .find(|&r| fits(r))
            .ok_or_else(|| self.bad(format!("B ({n}×{bc}) and D ({l}×{dc}) fit no number of inputs with m = {m}")))
    }

    fn model(&self) -> crate::Result<LpvModel> {
        let (n, a_cols, _) = self.need("A")?;
        if n == 0 {
            return Err(self.bad("`A` is empty"));
        }
        let m = match self.count("m")? {
            Some(m) => m,
            None if a_cols % n == 0 => a_cols / n,
            None => return Err(self.bad(format!("`A` is {n}×{a_cols}, not n × n·m"))),
        };
        if a_cols != n * m {
            return Err(self.bad(format!("`A` is {n}×{a_cols}, expected n × n·m = {n}×{} with m = {m}", n * m)));
        }
        let l = self.need("C")?.0;
        let r = self.inputs(n, l, m)?;
        let a = self.blocks("A", n, n, m)?;
        let (b, c, d, k) = (self.blocks("B", n, r, m)?, self.blocks("C", l, n, m)?, self.blocks("D", l, r, m)?, self.blocks("K", n, l, m)?);
        if a.len() != m {
            return Err(self.bad(format!("`A` must hold m = {m} matrices")));
        }
        let mut model = LpvModel::new(a, b, c, d, k).map_err(|e| match e {
            crate::Error::ModelFormat(msg) => self.bad(msg),
            other => other,
        })?;
        model.sample_time = match self.matrix("Ts")? {
            None | Some((1, 1, [0.0])) => None,
            Some((1, 1, [dt])) if dt.is_finite() && *dt > 0.0 => Some(*dt),
            Some(_) => return Err(self.bad("`Ts` must be one positive number, or 0 for none")),
        };
        let offset = |name: &str, len: usize| -> crate::Result<Vec<f64>> {
            match self.matrix(name)? {
                None => Ok(vec![0.0; len]),
                Some((rows, 1, v)) if rows == len => Ok(v.to_vec()),
                Some((rows, cols, _)) => Err(self.bad(format!("`{name}` is {rows}×{cols}, expected {len}×1"))),
            }
        };
        let (u0, y0) = (offset("u0", r)?, offset("y0", l)?);
        // Zeros are the export's "no operating point".
        let offsets = (u0.iter().chain(&y0).any(|&v| v != 0.0)).then_some(super::Offsets { u: u0, y: y0 });
        model = model.with_offsets(offsets)?;
        if let Some(v) = self.vars.iter().find(|v| v.name == "provenance") {
            let text = v.text.as_deref().ok_or_else(|| self.bad("`provenance` must be text (the JSON the export wrote)"))?;
            #[derive(serde::Deserialize)]
            struct Record {
                method: Option<super::Provenance>,
                #[serde(default)]
                singular_values: Vec<f64>,
            }
            let record: Record = serde_json::from_str(text).map_err(|e| self.bad(format!("`provenance` is not the export's JSON: {e}")))?;
            model.method = record.method;
            model.singular_values = record.singular_values;
        }
        Ok(model)
    }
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
            ("r", (1, 1, vec![self.inputs() as f64])),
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
        if self.method.is_some() || !self.singular_values.is_empty() {
            let text = serde_json::json!({ "method": self.method, "singular_values": self.singular_values }).to_string();
            vars.push(("provenance", MatValue::Text(ascii_json(&text))));
        }
        write_mat("MATLAB 5.0 MAT-file, written by lpvsid (an LPV state-space model)", &vars)
    }

    /// The model from a `.mat` file's bytes in the toolbox's layout (module
    /// documentation): what [`LpvModel::to_mat`] writes, the same variables
    /// saved again by MATLAB or Octave (`save(file, '-struct', 'model',
    /// '-v7')`), or a PBSID toolbox model's A, B, C, D, K and m. `r` (or
    /// `u0`) tells a constant B or D from a varying one; without either,
    /// the toolbox's convention decides where the sizes fit both readings:
    /// m blocks. `file` names the source in errors.
    #[cfg(feature = "formats")]
    pub fn from_mat(bytes: &[u8], file: &str) -> crate::Result<Self> {
        let vars = crate::data::mat::read_mat(bytes, file)?;
        MatModel { vars: &vars, file }.model()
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
