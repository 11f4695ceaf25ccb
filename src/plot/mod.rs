//! Plots of studies and models, as SVG or PNG files (plotters): VAF
//! histograms (thesis Fig. 3.4, 3.9), eigenvalue scatter against the true
//! eigenvalues (Fig. 3.3, 3.8, 4.3), Bode magnitude at frozen scheduling with
//! the Monte-Carlo spread (Fig. 3.10, 4.8), lines such as VAF against the
//! past window (Fig. 4.4) and singular values for the order choice.
//!
//! The format follows the file's extension (`.svg` or `.png`). Text is set in
//! DejaVu Sans, embedded in the binary (Bitstream Vera licence, in
//! `src/plot/DejaVuSans-LICENSE.txt`), so plots need no system fonts.
//!
//! This module draws what it is given; it computes no statistics of its own
//! beyond bin counts and the spread envelope it is asked for.

use crate::error::{Error, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

pub mod results;

const FONT: &[u8] = include_bytes!("DejaVuSans.ttf");
const SIZE: (u32, u32) = (800, 560);

/// The line and marker colours, in series order.
const PALETTE: [RGBColor; 6] = [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(255, 127, 14), RGBColor(148, 103, 189), RGBColor(23, 190, 207)];

fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The font is embedded and known to parse; a failure would show as
        // a drawing error naming the file.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

fn plot_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::InvalidOption { option: "--out".into(), message: format!("{}: drawing failed: {e}", path.display()) }
}

/// A drawing routine generic over the two backends (plotters' backends are
/// distinct types; each plot is written once as a generic function).
trait Draw {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> std::result::Result<(), String>;
}

fn render(path: &Path, plot: &impl Draw) -> Result<()> {
    struct Both<'a, P: Draw>(&'a P);
    impl<P: Draw> Both<'_, P> {
        fn run(&self, path: &Path) -> Result<()> {
            register_font();
            let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
            }
            match ext.as_deref() {
                Some("svg") => finish(path, SVGBackend::new(path, SIZE).into_drawing_area(), self.0),
                Some("png") => finish(path, BitMapBackend::new(path, SIZE).into_drawing_area(), self.0),
                _ => Err(Error::option("--out", format!("{}: the plot format follows the extension, .svg or .png", path.display()))),
            }
        }
    }
    fn finish<DB: DrawingBackend>(path: &Path, root: DrawingArea<DB, Shift>, plot: &impl Draw) -> Result<()> {
        root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
        plot.draw(&root).map_err(|e| plot_error(path, e))?;
        root.present().map_err(|e| plot_error(path, e))
    }
    Both(plot).run(path)
}

fn e2s(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// Finite values only, and an error naming the series if none is left.
fn finite_range(values: impl Iterator<Item = f64>, what: &str) -> std::result::Result<(f64, f64), String> {
    let (lo, hi) = values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if !(lo.is_finite() && hi.is_finite()) {
        return Err(format!("{what}: no finite values to plot"));
    }
    Ok(if hi > lo { (lo, hi) } else { (lo - 0.5 * lo.abs().max(1.0), hi + 0.5 * hi.abs().max(1.0)) })
}

/// A histogram of VAF values (%), one bar series per named sample, bins of
/// `bin` percentage points over 0–100 (thesis Fig. 3.4: 2 %).
pub struct Histogram<'a> {
    /// Title above the plot.
    pub title: &'a str,
    /// Named samples (e.g. one per output), values in %.
    pub series: &'a [(String, Vec<f64>)],
    /// Bin width in percentage points.
    pub bin: f64,
}

impl Draw for Histogram<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        if !(self.bin > 0.0 && self.bin <= 100.0) {
            return Err(format!("bin width {} must lie in (0, 100]", self.bin));
        }
        let bins = (100.0 / self.bin).ceil() as usize;
        let counts: Vec<Vec<usize>> = self
            .series
            .iter()
            .map(|(_, v)| {
                let mut c = vec![0usize; bins];
                for &x in v.iter().filter(|x| x.is_finite()) {
                    c[((x.clamp(0.0, 100.0) / self.bin) as usize).min(bins - 1)] += 1;
                }
                c
            })
            .collect();
        let top = counts.iter().flatten().copied().max().unwrap_or(0).max(1);
        let mut chart = ChartBuilder::on(root)
            .caption(self.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..100.0, 0.0..(top as f64 * 1.1))
            .map_err(e2s)?;
        chart.configure_mesh().x_desc("VAF (%)").y_desc("number of data sets").draw().map_err(e2s)?;
        let k = self.series.len().max(1) as f64;
        for (s, ((name, _), c)) in self.series.iter().zip(&counts).enumerate() {
            let col = colour(s);
            let w = self.bin / k;
            chart
                .draw_series(c.iter().enumerate().filter(|(_, &n)| n > 0).map(|(b, &n)| {
                    let x0 = b as f64 * self.bin + s as f64 * w;
                    Rectangle::new([(x0, 0.0), (x0 + w, n as f64)], col.mix(0.75).filled())
                }))
                .map_err(e2s)?
                .label(name.as_str())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 10, y + 5)], col.filled()));
        }
        chart.configure_series_labels().position(SeriesLabelPosition::UpperLeft).background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(e2s)?;
        Ok(())
    }
}

/// Estimated eigenvalues (one marker per run and eigenvalue) against the
/// true ones (crosses), with the unit circle.
pub struct EigenScatter<'a> {
    /// Title above the plot.
    pub title: &'a str,
    /// Named groups of estimated eigenvalues as [re, im] (e.g. one per local model A_i).
    pub estimated: &'a [(String, Vec<[f64; 2]>)],
    /// The true eigenvalues, if known.
    pub truth: &'a [[f64; 2]],
}

impl Draw for EigenScatter<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        let all = self.estimated.iter().flat_map(|(_, v)| v.iter()).chain(self.truth.iter());
        let reach = all.flat_map(|z| [z[0].abs(), z[1].abs()]).filter(|v| v.is_finite()).fold(1.0f64, f64::max).min(10.0) * 1.05;
        let mut chart = ChartBuilder::on(root)
            .caption(self.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(-reach..reach, -reach..reach)
            .map_err(e2s)?;
        chart.configure_mesh().x_desc("real axis").y_desc("imaginary axis").draw().map_err(e2s)?;
        let circle: Vec<(f64, f64)> = (0..=360).map(|d| (d as f64).to_radians()).map(|t| (t.cos(), t.sin())).collect();
        chart.draw_series(LineSeries::new(circle, BLACK.mix(0.4))).map_err(e2s)?;
        for (s, (name, pts)) in self.estimated.iter().enumerate() {
            let col = colour(s);
            chart
                .draw_series(pts.iter().filter(|z| z[0].is_finite() && z[1].is_finite()).map(|z| Circle::new((z[0], z[1]), 2, col.mix(0.6).filled())))
                .map_err(e2s)?
                .label(name.as_str())
                .legend(move |(x, y)| Circle::new((x + 5, y), 3, col.filled()));
        }
        if !self.truth.is_empty() {
            chart
                .draw_series(self.truth.iter().map(|z| Cross::new((z[0], z[1]), 7, BLACK.stroke_width(2))))
                .map_err(e2s)?
                .label("true")
                .legend(|(x, y)| Cross::new((x + 5, y), 5, BLACK.stroke_width(2)));
        }
        chart.configure_series_labels().position(SeriesLabelPosition::UpperLeft).background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(e2s)?;
        Ok(())
    }
}

/// Named (x, y) line series, with optional logarithmic axes and markers.
pub struct Lines<'a> {
    /// Title above the plot.
    pub title: &'a str,
    /// x-axis label.
    pub x_label: &'a str,
    /// y-axis label.
    pub y_label: &'a str,
    /// Named series of (x, y) points.
    pub series: &'a [(String, Vec<(f64, f64)>)],
    /// Logarithmic x axis (values ≤ 0 are left out).
    pub log_x: bool,
    /// Logarithmic y axis (values ≤ 0 are left out).
    pub log_y: bool,
    /// Draw a marker at every point.
    pub markers: bool,
}

impl Draw for Lines<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        let keep = |(x, y): &(f64, f64)| x.is_finite() && y.is_finite() && (!self.log_x || *x > 0.0) && (!self.log_y || *y > 0.0);
        let pts = || self.series.iter().flat_map(|(_, v)| v.iter().copied()).filter(keep);
        let (x0, x1) = finite_range(pts().map(|p| p.0), "x")?;
        let (y0, y1) = finite_range(pts().map(|p| p.1), "y")?;
        let pad = |lo: f64, hi: f64, log: bool| if log { (lo / 1.5, hi * 1.5) } else { (lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo)) };
        let (x0, x1) = pad(x0, x1, self.log_x);
        let (y0, y1) = pad(y0, y1, self.log_y);
        let mut builder = ChartBuilder::on(root);
        builder.caption(self.title, ("sans-serif", 20)).margin(12).x_label_area_size(40).y_label_area_size(60);
        macro_rules! body {
            ($chart:expr) => {{
                let mut chart = $chart;
                chart.configure_mesh().x_desc(self.x_label).y_desc(self.y_label).draw().map_err(e2s)?;
                for (s, (name, v)) in self.series.iter().enumerate() {
                    let col = colour(s);
                    let line: Vec<(f64, f64)> = v.iter().copied().filter(keep).collect();
                    chart.draw_series(LineSeries::new(line.clone(), col.stroke_width(2))).map_err(e2s)?.label(name.as_str()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], col.stroke_width(2)));
                    if self.markers {
                        chart.draw_series(line.iter().map(|&p| Circle::new(p, 3, col.filled()))).map_err(e2s)?;
                    }
                }
                if self.series.len() > 1 {
                    chart.configure_series_labels().position(SeriesLabelPosition::LowerRight).background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(e2s)?;
                }
            }};
        }
        match (self.log_x, self.log_y) {
            (false, false) => body!(builder.build_cartesian_2d(x0..x1, y0..y1).map_err(e2s)?),
            (true, false) => body!(builder.build_cartesian_2d((x0..x1).log_scale(), y0..y1).map_err(e2s)?),
            (false, true) => body!(builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale()).map_err(e2s)?),
            (true, true) => body!(builder.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale()).map_err(e2s)?),
        }
        Ok(())
    }
}

/// Bode magnitude (dB) over frequency: the estimates' spread (thin lines, or
/// the min–max band with the median when there are many) against the truth.
pub struct BodeSpread<'a> {
    /// Title above the plot.
    pub title: &'a str,
    /// Frequencies of the points (x axis, logarithmic).
    pub frequency: &'a [f64],
    /// x-axis label (e.g. "frequency (rad/sample)" or "frequency (Hz)").
    pub x_label: &'a str,
    /// Magnitude in dB of each estimated model at every frequency.
    pub estimates: &'a [Vec<f64>],
    /// Magnitude in dB of the true system, if known.
    pub truth: Option<&'a [f64]>,
}

impl Draw for BodeSpread<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        let nf = self.frequency.len();
        if nf < 2 || self.frequency.iter().any(|&w| !(w > 0.0 && w.is_finite())) {
            return Err("a Bode plot needs at least 2 positive, finite frequencies".into());
        }
        if let Some(bad) = self.estimates.iter().chain(self.truth.map(|t| t.to_vec()).as_ref()).find(|m| m.len() != nf) {
            return Err(format!("a magnitude curve has {} points, the frequency grid {nf}", bad.len()));
        }
        let (y0, y1) = finite_range(self.estimates.iter().flatten().chain(self.truth.into_iter().flatten()).copied(), "magnitude")?;
        // A transmission zero (e.g. Tustin's at the Nyquist frequency) would
        // stretch the axis to −300 dB: show the top 100 dB.
        let y0 = y0.max(y1 - 100.0);
        let (f0, f1) = (self.frequency[0], self.frequency[nf - 1]);
        let mut chart = ChartBuilder::on(root)
            .caption(self.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d((f0..f1).log_scale(), (y0 - 3.0)..(y1 + 3.0))
            .map_err(e2s)?;
        chart.configure_mesh().x_desc(self.x_label).y_desc("magnitude (dB)").draw().map_err(e2s)?;
        let est = colour(0);
        let curve = |m: &[f64]| -> Vec<(f64, f64)> { self.frequency.iter().copied().zip(m.iter().copied()).filter(|p| p.1.is_finite()).map(|(f, v)| (f, v.max(y0 - 3.0))).collect() };
        let mut first = true;
        for m in self.estimates {
            let s = chart.draw_series(LineSeries::new(curve(m), est.mix(0.35))).map_err(e2s)?;
            if first {
                s.label(format!("identified ({} models)", self.estimates.len())).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], est.stroke_width(2)));
                first = false;
            }
        }
        if let Some(t) = self.truth {
            chart.draw_series(LineSeries::new(curve(t), BLACK.stroke_width(2))).map_err(e2s)?.label("true").legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK.stroke_width(2)));
        }
        chart.configure_series_labels().position(SeriesLabelPosition::LowerLeft).background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(e2s)?;
        Ok(())
    }
}

/// Writes a [`Histogram`] to `path` (`.svg` or `.png`).
pub fn histogram(path: &Path, plot: &Histogram<'_>) -> Result<()> {
    render(path, plot)
}

/// Writes an [`EigenScatter`] to `path` (`.svg` or `.png`).
pub fn eigen_scatter(path: &Path, plot: &EigenScatter<'_>) -> Result<()> {
    render(path, plot)
}

/// Writes [`Lines`] to `path` (`.svg` or `.png`).
pub fn lines(path: &Path, plot: &Lines<'_>) -> Result<()> {
    render(path, plot)
}

/// Writes a [`BodeSpread`] to `path` (`.svg` or `.png`).
pub fn bode_spread(path: &Path, plot: &BodeSpread<'_>) -> Result<()> {
    render(path, plot)
}

/// `n` frequencies spaced logarithmically from `lo` to `hi`.
pub fn log_grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let n = n.max(2);
    (0..n).map(|i| lo * (hi / lo).powf(i as f64 / (n - 1) as f64)).collect()
}
