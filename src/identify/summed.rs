//! One LPV identification summed over records that need not fit one
//! machine: the primal route as sums over samples, and with several
//! records a sum over records, each record's share computed where the
//! record is and the shares merged.
//!
//! Every quantity of the primal route that reads the data is such a sum:
//!
//! 1. [`PartialGram::of`] a record: the Gram matrix [Φ; Y][Φ; Y]ᵀ of each
//!    regression (the sum the one-machine primal route forms), and the
//!    state regressor's Z0 Z0ᵀ (the leading block of the first
//!    regression's Gram wherever its rows lead that regressor, as they do
//!    with a constant C). [`PartialGram::merge`] adds them.
//!    [`PartialGram::finish`] solves the regressions (λ by GCV over all the
//!    records' columns, as one machine would), gathers W with Γ·K·Z0 =
//!    W·Z0, and takes the eigendecomposition of W (Z0 Z0ᵀ) Wᵀ = Γ·K·Z0
//!    (Γ·K·Z0)ᵀ: its eigenvalues are the squared singular values of
//!    Γ·K·Z0 and its eigenvectors the left singular vectors, U. (A small
//!    σ_i carries the rounding of σ_1², ε·(σ_1/σ_i)² relative: 1.4e-11 at
//!    most on §4.8.1's noise-level values, 1e-15 on the model's own n.)
//!    The result, a [`SummedProjection`], is small (f·l × q).
//! 2. The states of a record are then x_{p+k} = U_nᵀ W z0_k, the one
//!    machine's Σ_n V_nᵀ up to the signs of U's columns (a change of state
//!    basis). [`SummedProjection::output_part`] of each record is the QR
//!    factor of the output equation's regressor and targets, merged as in
//!    step 1; [`SummedProjection::output_equation`] solves it (C, D) with
//!    the one machine's minimum-norm solve and rank tolerance.
//! 3. [`SummedProjection::state_part`] of each record regresses x_{k+1} on
//!    the state, input and innovation terms (the innovations from step 2),
//!    pairs taken within the record; merged, [`SummedProjection::model`]
//!    solves A, B, K and returns the model.
//!
//! Three passes over the records, each a map and a sum; what crosses
//! between machines is a few q × q matrices (q the primal regressor's
//! rows). The work is the one machine's on every row: 8 records of §4.8.1
//! summed one after the other took 1.06–1.28× its primal route's time
//! before that route dropped exactly dependent rows (Python, 400 to 12 500
//! samples a record, dev-2c-zen; BENCHMARKS.md). A sequential merge in
//! record order gives the very Gram matrices of every row of the records
//! joined as experiments (the same blocks, added in the same order). The
//! one-machine primal route forms its Gram on the rows that are not exact
//! combinations of others (`kernel::Reduction`, an orthonormal change of
//! basis the sums do not make), so the models agree to rounding at a fixed
//! λ and to GCV's search tolerance (~1e-6 relative in λ) with GCV.
//!
//! Supported: `lpv-pbsid-opt` and `lpv-pbsid` with every structure and
//! regularisation but `bpdn:cv` (its held-out columns are a quarter of one
//! record), bilinear identification included (µ = [1; u] is built record by
//! record). Refused by name: scaling and offsets (they need the whole
//! data's moments first), the refinement (it needs every record at once),
//! and the kernel form's row selection.
//!
//! Each part has `to_bytes` and `from_bytes` (a versioned binary form), so
//! parts travel between processes (the Python package pickles them).

use super::lpv::{gather_w, windows, Parts};
use super::params::{Checked, Form, LpvChecked, OffsetMode, Order, ParamGuard, Params, Selection};
use super::projection::largest_gap;
use super::realise::{regressor_cols_at, split, Part};
use super::settings::Setting;

use crate::data::Dataset;
use crate::error::{Error, Result};
use crate::kernel::{primal_gram_cpu, KernelData, PrimalLayout};
use crate::linalg::{r_factor, solve_from_r};
use crate::model::{Dependence, LpvModel, SolveRecord, Structure};
use faer::{Mat, MatRef};
use serde::{Deserialize, Serialize};

/// What every part of one summed identification shares: the parameters
/// that shape the sums and the data's dimensions. Parts merge only with
/// parts of the same setup.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Setup {
    method: String,
    past: usize,
    future: usize,
    order: Option<usize>,
    feedthrough: bool,
    structure: String,
    regularisation: String,
    bilinear: bool,
    inputs: usize,
    outputs: usize,
    scheduling: usize,
}

/// The LPV method's checked parameters, refusing by name what a sum over
/// records cannot do.
fn lpv_checked(params: &Params) -> Result<LpvChecked> {
    let opts = match ParamGuard::check(params)? {
        Checked::Lpv(c) => c,
        _ => {
            return Err(Error::param(
                "method",
                format!("{}: an identification summed over records is for the LPV methods (lpv-pbsid, lpv-pbsid-opt)", params.method()),
            ))
        }
    };
    let refuse = |name: &str, why: &str| Err(Error::param(name, format!("{why}: an identification summed over records cannot")));
    if opts.common.scale {
        return refuse("scale", "scaling needs every record's variance before the first sum");
    }
    if opts.common.offsets != OffsetMode::None {
        return refuse("offsets", "removing the means needs every record's before the first sum");
    }
    if opts.common.refine.criterion != crate::refine::Refinement::None {
        return refuse("refine", "the refinement needs every record at once");
    }
    if opts.selection != Selection::All {
        return refuse("selection", "row selection is the kernel form's; the sums are the primal form's");
    }
    if opts.form == Form::Kernel {
        return refuse("form", "the kernel form is Ñ × Ñ over every record at once; the sums are the primal form's");
    }
    if opts.regularisation == crate::solve::Regularisation::BPDN_CV {
        return refuse("regularisation", "bpdn:cv holds out a quarter of the columns");
    }
    Ok(opts)
}

impl Setup {
    fn new(opts: &LpvChecked, data: &Dataset) -> Setup {
        Setup {
            method: opts.method().name().to_string(),
            past: opts.past(),
            future: opts.future(),
            order: match opts.windows.order {
                Order::Fixed(n) => Some(n),
                Order::LargestGap => None,
            },
            feedthrough: opts.windows.feedthrough,
            structure: opts.resolved_structure().to_string(),
            regularisation: opts.regularisation.to_string(),
            bilinear: opts.bilinear,
            inputs: data.inputs(),
            outputs: data.outputs(),
            scheduling: data.scheduling(),
        }
    }

    /// The checked parameters again, from the setup alone.
    fn checked(&self) -> Result<LpvChecked> {
        let mut p = Params::new(self.method.parse()?, self.past, self.future);
        let flag = |b: bool| if b { "true" } else { "false" };
        let mut settings = vec![
            Setting::parse("bilinear", flag(self.bilinear))?,
            Setting::parse("feedthrough", flag(self.feedthrough))?,
            Setting::parse("structure", &self.structure)?,
            Setting::parse("regularisation", &self.regularisation)?,
        ];
        if let Some(n) = self.order {
            settings.push(Setting::parse("order", &n.to_string())?);
        }
        p.set_all(settings)?;
        lpv_checked(&p)
    }

    /// The data's layout without data: the dimensions the row tables need.
    fn dims(&self) -> KernelData {
        KernelData { u: vec![], y: vec![], mu: vec![], r: self.inputs, l: self.outputs, m: self.scheduling.max(1), n: 0 }
    }

    /// Refuses a record of other dimensions, naming them.
    fn check(&self, data: &Dataset, index: &str) -> Result<()> {
        let have = (data.inputs(), data.outputs(), data.scheduling());
        let want = (self.inputs, self.outputs, self.scheduling);
        if have != want {
            return Err(Error::dims(
                format!("{index}: channels (inputs, outputs, scheduling)"),
                format!("{want:?} as the first record"),
                format!("{have:?}"),
            ));
        }
        Ok(())
    }

    /// Refuses to merge parts of different setups, naming the first field
    /// that differs.
    fn same(&self, other: &Setup) -> Result<()> {
        if self == other {
            return Ok(());
        }
        let a = serde_json::to_value(self).expect("a setup serialises");
        let b = serde_json::to_value(other).expect("a setup serialises");
        let field = a.as_object().and_then(|o| o.iter().find(|(k, v)| b.get(k.as_str()) != Some(v)).map(|(k, v)| (k.clone(), v.clone())));
        let (name, value) = field.unwrap_or_default();
        Err(Error::param(
            "partial",
            format!("parts of different identifications cannot merge: {name} is {value} here and {} there", b[&name]),
        ))
    }
}

/// The record's single experiment, or a refusal: each part is one record's.
fn one_record(data: &Dataset) -> Result<()> {
    if data.experiments().len() > 1 {
        return Err(Error::param(
            "records",
            format!("the data hold {} experiments: make one part per record and merge them", data.experiments().len()),
        ));
    }
    Ok(())
}

/// Whether the state regressor's rows are the first rows of the regression
/// `reg` (the same row table up to q_s): then its Gram is the leading
/// block of the regression's.
fn leads(state: &PrimalLayout, reg: &PrimalLayout) -> bool {
    let n = state.rows() * state.stride;
    state.stride == reg.stride && reg.desc.len() >= n && state.desc[..] == reg.desc[..n]
}

/// The factor of two stacked factors (a merge of tall-skinny QRs).
fn stacked(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    let q = a.ncols();
    let mut both = Mat::zeros(a.nrows() + b.nrows(), q);
    both.as_mut().subrows_mut(0, a.nrows()).copy_from(a);
    both.as_mut().subrows_mut(a.nrows(), b.nrows()).copy_from(b);
    r_factor(both)
}

/// One record's share of the projection (step 1 of the module documentation).
#[derive(Clone, Debug)]
pub struct PartialGram {
    setup: Setup,
    /// Per regression, [Φ; Y][Φ; Y]ᵀ ((q + l) × (q + l)).
    grams: Vec<Mat<f64>>,
    /// Z0 Z0ᵀ (q_s × q_s), or nothing (0 × 0) where the state regressor's
    /// rows lead the first regression's, whose Gram then holds it.
    state: Mat<f64>,
    columns: usize,
    records: usize,
}

impl PartialGram {
    /// The share of one record (a single experiment): its regressions'
    /// Gram matrices and its state regressor's Gram. The parameters are
    /// those of [`crate::identify()`]; what a sum cannot do is refused by
    /// name (module documentation). The memory limit bounds the share's
    /// matrices.
    pub fn of(record: &Dataset, params: &Params) -> Result<Self> {
        let opts = lpv_checked(params)?;
        one_record(record)?;
        // Bilinear identification schedules on [1; u], record by record.
        let work = super::family::Family::shape(&opts, record)?;
        let record = work.as_ref();
        let setup = Setup::new(&opts, record);
        let (p, f) = (opts.past(), opts.future());
        if record.outputs() == 0 {
            return Err(Error::NoOutputs);
        }
        if record.scheduling() > 0 {
            record.check_affine()?;
        }
        let nt = record.check_windows(p, f, 1, "a record's share needs at least one whole window")?;
        let kd = KernelData::new(record);
        let parts = Parts::new(&opts);
        let regs: Vec<PrimalLayout> =
            windows(&opts).map(|w| PrimalLayout::new(&kd, &parts.primal(w, true), usize::MAX)).collect::<Result<_>>()?;
        let state = PrimalLayout::new(&kd, &parts.primal(p, false), usize::MAX)?;
        let qs = state.rows();
        let shared = leads(&state, &regs[0]);
        let bytes = 8 * regs.iter().map(|r| (r.rows() as u64).pow(2)).sum::<u64>() + if shared { 0 } else { 8 * (qs as u64).pow(2) };
        if bytes > opts.common.memory_limit {
            return Err(Error::TooBig {
                what: format!(
                    "a record's share of the primal sums ({} regressor rows)",
                    regs.iter().map(|r| r.regressors).max().unwrap_or(0)
                ),
                bytes,
                limit: opts.common.memory_limit,
                hint: "a smaller past window, or a structure with fewer varying matrices".into(),
            });
        }
        let grams = regs.iter().map(|reg| primal_gram_cpu(&kd, reg, 0..nt)).collect::<Result<Vec<_>>>()?;
        let r = if shared { Mat::zeros(0, 0) } else { primal_gram_cpu(&kd, &state, 0..nt)? };
        Ok(PartialGram { setup, grams, state: r, columns: nt, records: 1 })
    }

    /// Adds another record's (or merged records') share. Merging in record
    /// order gives the Gram matrices of every regressor row of the records
    /// joined as experiments, to the bit; any order gives them to rounding.
    /// (The one-machine primal route drops exactly dependent rows first,
    /// `kernel::Reduction`: its model agrees to rounding at a fixed λ, and
    /// to GCV's search tolerance, ~1e-6 relative in λ, with GCV.)
    pub fn merge(&mut self, other: &PartialGram) -> Result<()> {
        self.setup.same(&other.setup)?;
        for (a, b) in self.grams.iter_mut().zip(&other.grams) {
            *a += b;
        }
        if self.state.nrows() != other.state.nrows() {
            return Err(Error::param("partial", "a share with and one without its own state Gram: not of one identification"));
        }
        self.state += &other.state;
        self.columns += other.columns;
        self.records += other.records;
        Ok(())
    }

    /// The records merged into this share.
    pub fn records(&self) -> usize {
        self.records
    }

    /// The regression columns Ñ summed (each record's whole windows).
    pub fn columns(&self) -> usize {
        self.columns
    }

    /// The projection of the merged records: the regressions solved over
    /// all their columns, W gathered, and the eigendecomposition of
    /// W·Z0·Z0ᵀ·Wᵀ (module documentation, step 1).
    pub fn finish(&self) -> Result<SummedProjection> {
        let opts = self.setup.checked()?;
        let (p, f, l) = (opts.past(), opts.future(), self.setup.outputs);
        if self.columns <= f * l {
            return Err(Error::dims(
                "summed regression columns",
                format!("more than f·l = {} (Γ·K·Z0 has f·l rows)", f * l),
                format!("{} from {} records", self.columns, self.records),
            ));
        }
        let kd = self.setup.dims();
        let parts = Parts::new(&opts);
        let state = PrimalLayout::new(&kd, &parts.primal(p, false), usize::MAX)?;
        let mut solved = Vec::new();
        let mut solves = Vec::new();
        for (window, g) in windows(&opts).zip(&self.grams) {
            let reg = PrimalLayout::new(&kd, &parts.primal(window, true), usize::MAX)?;
            let q = reg.regressors;
            let y_energy: f64 = (0..l).map(|c| g[(q + c, q + c)]).sum();
            let sol = crate::solve::solve_gram(
                g.as_ref().submatrix(0, 0, q, q),
                g.as_ref().submatrix(q, 0, l, q),
                y_energy,
                self.columns,
                &opts.regularisation,
            )?;
            let r = &sol.report;
            solves.push(SolveRecord {
                lambda: r.lambda,
                rank: r.rank,
                gcv: (!r.gcv_curve.is_empty()).then(|| r.gcv_curve.iter().map(|&(x, g)| [x, g]).collect()),
            });
            solved.push((reg, sol.coefficients));
        }
        let w = gather_w(&opts, &state, &solved, l);
        // Γ·K·Z0 = W Z0: Γ·K·Z0 (Γ·K·Z0)ᵀ = W (Z0 Z0ᵀ) Wᵀ (f·l × f·l), whose
        // eigenvalues are the squared singular values and whose
        // eigenvectors are the left singular vectors U.
        let qs = state.rows();
        let gz = if self.state.nrows() == 0 { self.grams[0].as_ref().submatrix(0, 0, qs, qs) } else { self.state.as_ref() };
        let m = &w * gz * w.transpose();
        let m = Mat::from_fn(m.nrows(), m.ncols(), |i, j| 0.5 * (m[(i, j)] + m[(j, i)]));
        let (vals, u) = crate::solve::symmetric_eigen(m.as_ref(), "W·Z0·Z0ᵀ·Wᵀ (Γ·K·Z0 squared, summed)")?;
        let mut s: Vec<f64> = vals.iter().map(|v| v.sqrt()).collect();
        s.resize((f * l).min(self.columns), 0.0);
        Ok(SummedProjection { setup: self.setup.clone(), opts, s, u, w, solves, columns: self.columns, records: self.records })
    }

    /// The share as bytes ([`PartialGram::from_bytes`] reads them back).
    pub fn to_bytes(&self) -> Vec<u8> {
        let header = serde_json::json!({ "setup": self.setup, "columns": self.columns, "records": self.records });
        let mut mats: Vec<MatRef<'_, f64>> = self.grams.iter().map(|g| g.as_ref()).collect();
        mats.push(self.state.as_ref());
        pack("partial-gram", &header, &mats)
    }

    /// A share from [`PartialGram::to_bytes`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let (header, mut mats) = unpack(bytes, "partial-gram")?;
        let setup: Setup = field(&header, "setup")?;
        let state = mats.pop().ok_or_else(|| bad("partial-gram", "no matrices"))?;
        Ok(PartialGram { setup, grams: mats, state, columns: field(&header, "columns")?, records: field(&header, "records")? })
    }
}

/// The projection of records summed (step 1's result): the singular
/// values of Γ·K·Z0, and what the states need, W and U.
#[derive(Clone, Debug)]
pub struct SummedProjection {
    setup: Setup,
    /// The setup's checked parameters, rebuilt once (from `finish` or the
    /// bytes) for every record the passes read.
    opts: LpvChecked,
    s: Vec<f64>,
    /// Γ·K·Z0's left singular vectors (f·l × min(f·l, q_s)).
    u: Mat<f64>,
    /// Γ·K·Z0 = W Z0 (f·l × q_s).
    w: Mat<f64>,
    solves: Vec<SolveRecord>,
    columns: usize,
    records: usize,
}

/// Which least squares a [`PartialLeastSquares`] is part of.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
enum Equation {
    /// y = C(µ) x + D(µ) u + e.
    Output,
    /// x₊ = A(µ) x + B(µ) u + K(µ) e.
    State,
}

/// One record's (or merged records') share of a realisation least squares:
/// the QR factor of [regressor | targets] (steps 2 and 3).
#[derive(Clone, Debug)]
pub struct PartialLeastSquares {
    setup: Setup,
    equation: Equation,
    order: usize,
    targets: usize,
    /// R of [Aᵀ | Bᵀ] ((q + targets) square).
    r: Mat<f64>,
    samples: usize,
    records: usize,
}

/// The output equation solved (step 2's result): C, D and whether the
/// innovations are zero (noise-free data), for the state equation.
#[derive(Clone, Debug)]
pub struct OutputEquation {
    setup: Setup,
    order: usize,
    /// [C_1 … | D_1 …] (l × q).
    cd: Mat<f64>,
    zero_innovation: bool,
}

impl SummedProjection {
    /// The singular values of Γ·K·Z0, largest first.
    pub fn singular_values(&self) -> &[f64] {
        &self.s
    }

    /// The records summed.
    pub fn records(&self) -> usize {
        self.records
    }

    /// The order the parameters ask for: the given one, or the largest gap.
    pub fn order(&self) -> usize {
        self.setup.order.unwrap_or_else(|| largest_gap(&self.s))
    }

    fn check_order(&self, n: usize) -> Result<()> {
        let (f, l) = (self.setup.future, self.setup.outputs);
        if n == 0 {
            return Err(Error::param("order", "the order must be at least 1"));
        }
        if n > f * l {
            return Err(Error::OrderTooLarge { order: n, max: f * l, future: f, outputs: l });
        }
        if n > self.u.ncols() || self.s[n - 1] <= 0.0 {
            return Err(Error::param("order", format!("order {n} exceeds the rank of the summed Γ·K·Z0")));
        }
        Ok(())
    }

    /// A record's states x_{p+k} = U_nᵀ W z0_k (n × Ñ_r), the record
    /// checked against the first one's dimensions.
    fn states(&self, record: &Dataset, n: usize) -> Result<(Mat<f64>, usize)> {
        self.check_order(n)?;
        self.setup.check(record, "record")?;
        let opts = &self.opts;
        let nt = record.check_windows(opts.past(), opts.future(), 1, "a record's share needs at least one whole window")?;
        let kd = KernelData::new(record);
        let state = PrimalLayout::new(&kd, &Parts::new(opts).primal(opts.past(), false), usize::MAX)?;
        let t = self.u.as_ref().subcols(0, n).transpose() * &self.w; // n × q_s
        let qs = state.rows();
        let tt: Vec<f64> = (0..qs).flat_map(|r| (0..n).map(move |i| (r, i))).map(|(r, i)| t[(i, r)]).collect();
        let mut values = vec![0.0; n * nt];
        let mut fill = |j: usize, z: &mut [f64]| state.fill_column(&kd, j, z);
        crate::linalg::times_columns(&tt, n, nt, &mut fill, &mut values);
        Ok((MatRef::from_column_major_slice(&values, n, nt).to_owned(), nt))
    }

    /// One record as the method sees it (bilinear: µ = [1; u]), refusing
    /// one of several experiments.
    fn shape<'a>(&self, record: &'a Dataset) -> Result<std::borrow::Cow<'a, Dataset>> {
        one_record(record)?;
        super::family::Family::shape(&self.opts, record)
    }

    /// The structure the realisation regresses with (constant for data
    /// without scheduling, as one machine does).
    fn structure(&self) -> Structure {
        if self.setup.scheduling <= 1 {
            Structure::CONSTANT
        } else {
            self.opts.resolved_structure()
        }
    }

    /// The scheduling the realisation reads: the record's, or µ ≡ 1 for
    /// data without scheduling (as one machine does).
    fn ones(record: &Dataset) -> Option<Mat<f64>> {
        (record.scheduling() <= 1).then(|| Mat::from_fn(1, record.samples(), |_, _| 1.0))
    }

    /// The output-equation regressor of a record's states: rows per
    /// column, [µ ⊗ x (or x) | µ ⊗ u (or u)].
    fn output_regressor(&self, record: &Dataset, mu: MatRef<'_, f64>, states: MatRef<'_, f64>, nt: usize) -> Mat<f64> {
        let p = self.setup.past;
        let structure = self.structure();
        let times: Vec<usize> = (p..p + nt).collect();
        let mut parts = vec![Part { s: states, dep: structure.c }];
        if self.setup.feedthrough {
            parts.push(Part { s: record.u().subcols(p, nt), dep: structure.d });
        }
        regressor_cols_at(&parts, mu, &times, None)
    }

    /// A record's share of the output equation (step 2).
    pub fn output_part(&self, record: &Dataset, n: usize) -> Result<PartialLeastSquares> {
        let work = self.shape(record)?;
        let record = work.as_ref();
        let (x, nt) = self.states(record, n)?;
        let ones = Self::ones(record);
        let mu = ones.as_ref().map_or(record.mu(), |o| o.as_ref());
        let reg = self.output_regressor(record, mu, x.as_ref(), nt);
        let y = record.y().subcols(self.setup.past, nt);
        let aug = side_by_side(reg.as_ref(), y.transpose());
        let targets = y.nrows();
        Ok(PartialLeastSquares {
            setup: self.setup.clone(),
            equation: Equation::Output,
            order: n,
            targets,
            r: r_factor(aug),
            samples: nt,
            records: 1,
        })
    }

    /// The output equation solved from the merged shares: C and D by the
    /// one machine's minimum-norm solve, and whether the innovations are
    /// zero (their energy below 1e-20 of the outputs', the one machine's
    /// 1e-10 of the norm).
    pub fn output_equation(&self, n: usize, sums: &PartialLeastSquares) -> Result<OutputEquation> {
        sums.expect(&self.setup, Equation::Output, n)?;
        let q = sums.r.nrows() - sums.targets;
        let r = sums.r.as_ref();
        let ls = solve_from_r(r.submatrix(0, 0, q, q), r.submatrix(0, q, q, sums.targets), sums.samples, "output equation")?;
        let residual = r.submatrix(q, q, sums.targets, sums.targets).squared_norm_l2();
        let total = r.subcols(q, sums.targets).squared_norm_l2();
        Ok(OutputEquation { setup: self.setup.clone(), order: n, cd: ls.theta, zero_innovation: residual <= 1e-20 * total })
    }

    /// A record's share of the state equation (step 3): x_{t+1} on
    /// [µ ⊗ x | µ ⊗ u | µ ⊗ ê] at t, the pairs within the record, ê the
    /// output equation's innovations.
    pub fn state_part(&self, record: &Dataset, n: usize, output: &OutputEquation) -> Result<PartialLeastSquares> {
        output.expect(&self.setup, n)?;
        let work = self.shape(record)?;
        let record = work.as_ref();
        let (x, nt) = self.states(record, n)?;
        if nt < 2 {
            return Err(Error::dims("record: state pairs", "at least 2 whole windows", nt));
        }
        let p = self.setup.past;
        let structure = self.structure();
        let ones = Self::ones(record);
        let mu = ones.as_ref().map_or(record.mu(), |o| o.as_ref());
        let reg = self.output_regressor(record, mu, x.as_ref(), nt);
        let y = record.y().subcols(p, nt);
        let mut e = y.to_owned();
        if output.zero_innovation {
            e.fill(0.0);
        } else {
            let fitted = crate::linalg::mul_seq(reg.as_ref(), output.cd.transpose());
            e -= fitted.transpose();
        }
        let cur: Vec<usize> = (0..nt - 1).collect();
        let times: Vec<usize> = cur.iter().map(|&j| p + j).collect();
        let a_dep = if structure.a == Dependence::Constant { Dependence::Constant } else { Dependence::Varying };
        let parts = [
            Part { s: x.as_ref(), dep: a_dep },
            Part { s: record.u().subcols(p, nt), dep: structure.b },
            Part { s: e.as_ref(), dep: structure.k },
        ];
        let reg = regressor_cols_at(&parts, mu, &times, Some(&cur));
        let next = x.as_ref().subcols(1, nt - 1);
        let aug = side_by_side(reg.as_ref(), next.transpose());
        Ok(PartialLeastSquares {
            setup: self.setup.clone(),
            equation: Equation::State,
            order: n,
            targets: n,
            r: r_factor(aug),
            samples: nt - 1,
            records: 1,
        })
    }

    /// The model from the output equation and the merged state-equation
    /// shares, with its provenance: the method's record, the solves' λ and
    /// GCV curves, the route "primal, summed over K records".
    pub fn model(&self, n: usize, output: &OutputEquation, sums: &PartialLeastSquares) -> Result<LpvModel> {
        output.expect(&self.setup, n)?;
        sums.expect(&self.setup, Equation::State, n)?;
        let structure = self.structure();
        if structure.a == Dependence::Constant && self.setup.scheduling > 1 {
            return Err(Error::param("structure", "a constant A is the periodic methods' structure"));
        }
        let (r_in, l, m) = (self.setup.inputs, self.setup.outputs, self.setup.scheduling.max(1));
        let q = sums.r.nrows() - sums.targets;
        let rr = sums.r.as_ref();
        let abk = solve_from_r(rr.submatrix(0, 0, q, q), rr.submatrix(0, q, q, n), sums.samples, "state equation")?.theta;
        let count = |d: Dependence| if d == Dependence::Varying { m } else { 1 };
        let (ma, mb, mk, mc, md) = (count(structure.a), count(structure.b), count(structure.k), count(structure.c), count(structure.d));
        let a = split(abk.as_ref(), 0, ma, n);
        let b = split(abk.as_ref(), ma * n, mb, r_in);
        let k = split(abk.as_ref(), ma * n + mb * r_in, mk, l);
        let c = split(output.cd.as_ref(), 0, mc, n);
        let d = if self.setup.feedthrough { split(output.cd.as_ref(), mc * n, md, r_in) } else { vec![Mat::zeros(l, r_in)] };
        let mut model = LpvModel::new(a, b, c, d, k)?;
        let mut method = super::family::Family::provenance(&self.opts, n);
        method.backend = Some("cpu-f64".into());
        method.route = Some(format!("primal, summed over {} records", self.records));
        method.solves = self.solves.clone();
        model.method = Some(method);
        model.singular_values = self.s.clone();
        Ok(model)
    }

    /// The projection as bytes ([`SummedProjection::from_bytes`]).
    pub fn to_bytes(&self) -> Vec<u8> {
        let header = serde_json::json!({ "setup": self.setup, "s": self.s, "solves": self.solves, "columns": self.columns, "records": self.records });
        pack("summed-projection", &header, &[self.u.as_ref(), self.w.as_ref()])
    }

    /// A projection from [`SummedProjection::to_bytes`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let (h, mut mats) = unpack(bytes, "summed-projection")?;
        if mats.len() != 2 {
            return Err(bad("summed-projection", "expected 2 matrices"));
        }
        let w = mats.pop().expect("two matrices");
        let u = mats.pop().expect("two matrices");
        let setup: Setup = field(&h, "setup")?;
        Ok(SummedProjection {
            opts: setup.checked()?,
            setup,
            s: field(&h, "s")?,
            u,
            w,
            solves: field(&h, "solves")?,
            columns: field(&h, "columns")?,
            records: field(&h, "records")?,
        })
    }
}

/// [A | B] for A (N × a) and B (N × b).
fn side_by_side(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    let mut out = Mat::zeros(a.nrows(), a.ncols() + b.ncols());
    out.as_mut().subcols_mut(0, a.ncols()).copy_from(a);
    out.as_mut().subcols_mut(a.ncols(), b.ncols()).copy_from(b);
    out
}

impl PartialLeastSquares {
    fn expect(&self, setup: &Setup, equation: Equation, n: usize) -> Result<()> {
        setup.same(&self.setup)?;
        if self.equation != equation || self.order != n {
            return Err(Error::param(
                "partial",
                format!(
                    "a share of the {:?} equation at order {}, where the {:?} equation at order {n} was asked",
                    self.equation, self.order, equation
                )
                .to_lowercase(),
            ));
        }
        Ok(())
    }

    /// Adds another record's share of the same least squares: the factor
    /// of the two factors stacked.
    pub fn merge(&mut self, other: &PartialLeastSquares) -> Result<()> {
        other.expect(&self.setup, self.equation, self.order)?;
        self.r = stacked(self.r.as_ref(), other.r.as_ref());
        self.samples += other.samples;
        self.records += other.records;
        Ok(())
    }

    /// The records merged into this share.
    pub fn records(&self) -> usize {
        self.records
    }

    /// The share as bytes ([`PartialLeastSquares::from_bytes`]).
    pub fn to_bytes(&self) -> Vec<u8> {
        let header = serde_json::json!({
            "setup": self.setup, "equation": self.equation, "order": self.order,
            "targets": self.targets, "samples": self.samples, "records": self.records,
        });
        pack("partial-least-squares", &header, &[self.r.as_ref()])
    }

    /// A share from [`PartialLeastSquares::to_bytes`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let (h, mut mats) = unpack(bytes, "partial-least-squares")?;
        let r = mats.pop().filter(|_| mats.is_empty()).ok_or_else(|| bad("partial-least-squares", "expected 1 matrix"))?;
        Ok(PartialLeastSquares {
            setup: field(&h, "setup")?,
            equation: field(&h, "equation")?,
            order: field(&h, "order")?,
            targets: field(&h, "targets")?,
            r,
            samples: field(&h, "samples")?,
            records: field(&h, "records")?,
        })
    }
}

impl OutputEquation {
    fn expect(&self, setup: &Setup, n: usize) -> Result<()> {
        setup.same(&self.setup)?;
        if self.order != n {
            return Err(Error::param("partial", format!("the output equation of order {}, where order {n} was asked", self.order)));
        }
        Ok(())
    }

    /// The output equation as bytes ([`OutputEquation::from_bytes`]).
    pub fn to_bytes(&self) -> Vec<u8> {
        let header = serde_json::json!({ "setup": self.setup, "order": self.order, "zero_innovation": self.zero_innovation });
        pack("output-equation", &header, &[self.cd.as_ref()])
    }

    /// An output equation from [`OutputEquation::to_bytes`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let (h, mut mats) = unpack(bytes, "output-equation")?;
        let cd = mats.pop().filter(|_| mats.is_empty()).ok_or_else(|| bad("output-equation", "expected 1 matrix"))?;
        Ok(OutputEquation { setup: field(&h, "setup")?, order: field(&h, "order")?, cd, zero_innovation: field(&h, "zero_innovation")? })
    }
}

/// The bytes' first line: the format and its version.
const MAGIC: &str = "lpvsid-summed-1";

fn bad(kind: &str, why: impl std::fmt::Display) -> Error {
    Error::param("partial", format!("not an lpvsid {kind}: {why}"))
}

/// `MAGIC kind\n`, the header's length (u64, little-endian) and JSON, then
/// each matrix as rows, cols (u64) and its values column by column (f64).
fn pack(kind: &str, header: &serde_json::Value, mats: &[MatRef<'_, f64>]) -> Vec<u8> {
    let mut out = format!("{MAGIC} {kind}\n").into_bytes();
    let h = header.to_string();
    out.extend_from_slice(&(h.len() as u64).to_le_bytes());
    out.extend_from_slice(h.as_bytes());
    out.extend_from_slice(&(mats.len() as u64).to_le_bytes());
    for m in mats {
        out.extend_from_slice(&(m.nrows() as u64).to_le_bytes());
        out.extend_from_slice(&(m.ncols() as u64).to_le_bytes());
        for j in 0..m.ncols() {
            for i in 0..m.nrows() {
                out.extend_from_slice(&m[(i, j)].to_le_bytes());
            }
        }
    }
    out
}

fn unpack(bytes: &[u8], kind: &str) -> Result<(serde_json::Value, Vec<Mat<f64>>)> {
    let first = format!("{MAGIC} {kind}\n");
    let rest = bytes.strip_prefix(first.as_bytes()).ok_or_else(|| {
        let line = String::from_utf8_lossy(&bytes[..bytes.len().min(48)]).lines().next().unwrap_or("").to_string();
        bad(kind, format!("the bytes start '{line}', not '{}'", first.trim_end()))
    })?;
    let mut pos = 0usize;
    let mut take = |n: usize| -> Result<&[u8]> {
        let s = rest.get(pos..pos + n).ok_or_else(|| bad(kind, "the bytes end early"))?;
        pos += n;
        Ok(s)
    };
    let word = |b: &[u8]| u64::from_le_bytes(b.try_into().expect("8 bytes")) as usize;
    let len = word(take(8)?);
    let header: serde_json::Value = serde_json::from_slice(take(len)?).map_err(|e| bad(kind, format!("its header: {e}")))?;
    let count = word(take(8)?);
    let mut mats = Vec::with_capacity(count.min(64));
    for _ in 0..count {
        let rows = word(take(8)?);
        let cols = word(take(8)?);
        let n = rows.checked_mul(cols).and_then(|n| n.checked_mul(8)).ok_or_else(|| bad(kind, "a matrix's size overflows"))?;
        let data = take(n)?;
        let values: Vec<f64> = data.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes"))).collect();
        mats.push(MatRef::from_column_major_slice(&values, rows, cols).to_owned());
    }
    if pos != rest.len() {
        return Err(bad(kind, "bytes left after the last matrix"));
    }
    Ok((header, mats))
}

fn field<T: serde::de::DeserializeOwned>(header: &serde_json::Value, name: &str) -> Result<T> {
    serde_json::from_value(header.get(name).cloned().unwrap_or(serde_json::Value::Null))
        .map_err(|e| Error::param("partial", format!("its header's {name}: {e}")))
}

/// One identification summed over `records` (each one experiment), all on
/// this machine: the three passes of the module documentation with a
/// sequential merge in record order. It shows the passes in one place and
/// is the reference the distributed runs are checked against; for records
/// that do not fit one machine, run the same passes where the records are.
pub fn identify_summed(records: &[Dataset], params: &Params) -> Result<LpvModel> {
    let (first, rest) = records.split_first().ok_or_else(|| Error::param("records", "no records to identify from"))?;
    let mut gram = PartialGram::of(first, params)?;
    for r in rest {
        gram.merge(&PartialGram::of(r, params)?)?;
    }
    let projection = gram.finish()?;
    let n = projection.order();
    let mut out = projection.output_part(first, n)?;
    for r in rest {
        out.merge(&projection.output_part(r, n)?)?;
    }
    let output = projection.output_equation(n, &out)?;
    let mut state = projection.state_part(first, n, &output)?;
    for r in rest {
        state.merge(&projection.state_part(r, n, &output)?)?;
    }
    projection.model(n, &output, &state)
}
