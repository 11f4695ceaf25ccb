//! `lpvsid export`: a model for the tools users already have.

use super::*;

/// What `export` writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum ExportFormat {
    /// A MATLAB level-5 MAT-file: A = [A1 … Am], B, C, D, K as the PBSID toolbox lays them out, m, Ts and an info line.
    Mat,
    /// A NumPy .npz archive with the same arrays.
    Npz,
    /// A Python module with frozen(mu) and frozen_statespace(mu) for python-control.
    PythonControl,
}

#[derive(Args)]
pub(crate) struct ExportArgs {
    /// The model: JSON (lpvsid-model-1), or a .mat file in the PBSID toolbox's layout
    #[arg(long)]
    pub(crate) model: PathBuf,
    /// The format.
    #[arg(long, value_enum)]
    pub(crate) to: ExportFormat,
    /// Where to write it.
    #[arg(long)]
    pub(crate) out: PathBuf,
}

pub(crate) fn export_cmd(a: &ExportArgs) -> Result<()> {
    lpvsid::output::check_writable(&a.out)?;
    let model = LpvModel::load(&a.model)?;
    let bytes = match a.to {
        ExportFormat::Mat => model.to_mat(),
        ExportFormat::Npz => model.to_npz()?,
        ExportFormat::PythonControl => model.to_python_control().into_bytes(),
    };
    lpvsid::output::atomic_write(&a.out, |w| w.write_all(&bytes))?;
    let layout = match model.scheduling() {
        1 => format!("an LTI model, A is {n} × {n}", n = model.order()),
        m => format!("A = [A1 … A{m}], n = {}", model.order()),
    };
    println!("model written to {} ({layout})", a.out.display());
    Ok(())
}
