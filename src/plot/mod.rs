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

#[cfg(feature = "cases")]
pub mod results;

const FONT: &[u8] = include_bytes!("DejaVuSans.ttf");
const SIZE: (u32, u32) = (800, 560);

/// The line and marker colours, in series order: ten hues that stay apart
/// in print and for the common colour-vision deficiencies (the "tab10"
/// set). A plot gives one colour per output and tells statistics apart by
/// line style, so ten outputs are distinct.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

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
    Error::param("out", format!("{}: drawing failed: {e}", path.display()))
}

/// A drawing routine generic over the two backends (plotters' backends are
/// distinct types; each plot is written once as a generic function).
trait Draw {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> std::result::Result<(), String>;
    /// Canvas size in pixels.
    fn size(&self) -> (u32, u32) {
        SIZE
    }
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
                Some("svg") => finish(path, SVGBackend::new(path, self.0.size()).into_drawing_area(), self.0),
                Some("png") => finish(path, BitMapBackend::new(path, self.0.size()).into_drawing_area(), self.0),
                _ => Err(Error::param("out", format!("{}: the plot format follows the extension, .svg or .png", path.display()))),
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

/// The legend, on a half-transparent white box, at `position`.
fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> std::result::Result<(), String> {
    chart.configure_series_labels().position(position).background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(e2s)
}

/// Tick labels for an axis of whole numbers (a window, an index, a count):
/// whole values are printed without decimals, any other tick is left blank.
fn integer_label(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{}", v.round() as i64)
    } else {
        String::new()
    }
}

/// Enough labels that an integer axis over `span` units can be ticked at
/// every unit (plotters then picks steps of 1, 2, 5, … that are whole).
fn integer_labels(span: f64) -> usize {
    (span.ceil() as usize + 1).clamp(2, 12)
}

/// Tick labels for a logarithmic axis: powers of ten as "1e-5", other ticks
/// with two significant digits (plotters' default prints 9.99999e-5).
fn log_label(v: &f64) -> String {
    if *v <= 0.0 || !v.is_finite() {
        return String::new();
    }
    let e = v.log10();
    if (e - e.round()).abs() < 1e-6 {
        let k = e.round() as i32;
        return if (-2..=3).contains(&k) { format!("{}", 10f64.powi(k)) } else { format!("1e{k}") };
    }
    if (1e-2..1e4).contains(v) {
        format!("{}", (v * 1e4).round() / 1e4)
    } else {
        format!("{v:.1e}")
    }
}

/// The corner of the plot with the fewest points (in axis fractions), for
/// the legend.
fn emptiest_corner(points: impl Iterator<Item = (f64, f64)>) -> SeriesLabelPosition {
    let mut count = [0usize; 4]; // upper left, upper right, lower left, lower right
    for (fx, fy) in points {
        if !(fx.is_finite() && fy.is_finite()) {
            continue;
        }
        let (left, right, up, low) = (fx < 0.45, fx > 0.55, fy > 0.55, fy < 0.45);
        for (i, hit) in [left && up, right && up, left && low, right && low].into_iter().enumerate() {
            count[i] += hit as usize;
        }
    }
    let best = (0..4).min_by_key(|&i| (count[i], [1, 0, 3, 2][i])).unwrap_or(3);
    [SeriesLabelPosition::UpperLeft, SeriesLabelPosition::UpperRight, SeriesLabelPosition::LowerLeft, SeriesLabelPosition::LowerRight][best]
        .clone()
}

/// A "nice" step (1, 2 or 5 × 10^k) of about `span / target`.
pub fn nice_step(span: f64, target: f64) -> f64 {
    let raw = (span / target).max(1e-12);
    let mag = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|&s| s >= raw).unwrap_or(10.0 * mag)
}

/// A histogram of VAF values (%), one bar series per named sample. By
/// default the range is fitted to the data (whole bins around the smallest
/// and largest value) with about 20 bins, so a study at 99.9 % is not one
/// bar at the edge; the thesis's figures (Fig. 3.4) use 2 % bins over
/// 0–100 %.
pub struct Histogram<'a> {
    /// Title above the plot.
    pub title: &'a str,
    /// Named samples (e.g. one per output), values in %.
    pub series: &'a [(String, Vec<f64>)],
    /// Bin width in percentage points (`None`: a 1-2-5 width giving about
    /// 20 bins over the data's range).
    pub bin: Option<f64>,
    /// The x range (`None`: fitted to the data, within 0–100).
    pub range: Option<(f64, f64)>,
}

impl Histogram<'_> {
    /// The bin width and the x range drawn.
    pub fn layout(&self) -> std::result::Result<(f64, f64, f64), String> {
        let (lo, hi) = finite_range(self.series.iter().flat_map(|(_, v)| v.iter().copied()), "VAF")?;
        let (lo, hi) = (lo.clamp(0.0, 100.0), hi.clamp(0.0, 100.0));
        let bin = match self.bin {
            Some(b) if b > 0.0 && b <= 100.0 => b,
            Some(b) => return Err(format!("bin width {b} must lie in (0, 100]")),
            None => nice_step((hi - lo).max(0.01), 20.0),
        };
        let (x0, x1) = match self.range {
            Some((a, b)) if b > a => (a, b),
            Some((a, b)) => return Err(format!("histogram range {a}–{b} is empty")),
            None => {
                let x0 = ((lo / bin).floor() * bin).max(0.0);
                let mut x1 = ((hi / bin).floor() + 1.0) * bin;
                if x1 > 100.0 && lo < 100.0 {
                    x1 = (100.0f64).max(x0 + bin);
                }
                (x0, x1)
            }
        };
        Ok((bin, x0, x1))
    }
}

impl Draw for Histogram<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        let (bin, x0, x1) = self.layout()?;
        let bins = (((x1 - x0) / bin).round() as usize).max(1);
        let counts: Vec<Vec<usize>> = self
            .series
            .iter()
            .map(|(_, v)| {
                let mut c = vec![0usize; bins];
                for &x in v.iter().filter(|x| x.is_finite()) {
                    let b = ((x - x0) / bin).floor();
                    if b >= 0.0 {
                        c[(b as usize).min(bins - 1)] += 1;
                    }
                }
                c
            })
            .collect();
        let top = counts.iter().flatten().copied().max().unwrap_or(0).max(1);
        let y1 = (top as f64 * 1.15).max(top as f64 + 1.0);
        let mut chart = ChartBuilder::on(root)
            .caption(self.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(x0..x1, 0.0..y1)
            .map_err(e2s)?;
        let decimals = if bin >= 1.0 { 0 } else { (-bin.log10()).ceil() as usize };
        let x_fmt = |v: &f64| format!("{v:.decimals$}");
        chart
            .configure_mesh()
            .x_desc(format!("VAF (%), bins of {bin} %"))
            .y_desc("number of data sets")
            .x_label_formatter(&x_fmt)
            .y_labels(integer_labels(y1))
            .y_label_formatter(&integer_label)
            .draw()
            .map_err(e2s)?;
        let k = self.series.len().max(1) as f64;
        for (s, ((name, _), c)) in self.series.iter().zip(&counts).enumerate() {
            let col = colour(s);
            let w = bin / k;
            chart
                .draw_series(c.iter().enumerate().filter(|(_, &n)| n > 0).map(|(b, &n)| {
                    let left = x0 + b as f64 * bin + s as f64 * w;
                    Rectangle::new([(left, 0.0), (left + w, n as f64)], col.mix(0.85).filled())
                }))
                .map_err(e2s)?
                .label(name.as_str())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 10, y + 5)], col.filled()));
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        Ok(())
    }
}

/// Estimated eigenvalues (one marker per run and eigenvalue) against the
/// true ones (crosses in the colour of their group), with the unit circle,
/// on axes of equal scale (the circle is round).
pub struct EigenScatter<'a> {
    /// Title above the plot.
    pub title: &'a str,
    /// Named groups of estimated eigenvalues as [re, im] (e.g. one per local model A_i).
    pub estimated: &'a [(String, Vec<[f64; 2]>)],
    /// The true eigenvalues per group, in the order of `estimated` (e.g. of
    /// the true A_i), each marked in its group's colour; empty if unknown.
    pub truth: &'a [(String, Vec<[f64; 2]>)],
}

/// Pixels of the eigenvalue plot's canvas (square), margin and label areas.
const EIGEN_SIZE: (u32, u32) = (720, 720);
const EIGEN_MARGIN: u32 = 12;
const EIGEN_X_LABELS: u32 = 40;
const EIGEN_Y_LABELS: u32 = 50;

impl Draw for EigenScatter<'_> {
    fn size(&self) -> (u32, u32) {
        EIGEN_SIZE
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        let all = self.estimated.iter().flat_map(|(_, v)| v.iter()).chain(self.truth.iter().flat_map(|(_, v)| v.iter()));
        let reach = all.flat_map(|z| [z[0].abs(), z[1].abs()]).filter(|v| v.is_finite()).fold(1.0f64, f64::max).min(10.0) * 1.05;
        // Equal scale: the plotting area's pixel width and height, after
        // the title, margins and label areas, set the ranges' ratio.
        let area = root.titled(self.title, ("sans-serif", 20)).map_err(e2s)?;
        let (w, h) = area.dim_in_pixel();
        let pw = w.saturating_sub(2 * EIGEN_MARGIN + EIGEN_Y_LABELS).max(1) as f64;
        let ph = h.saturating_sub(2 * EIGEN_MARGIN + EIGEN_X_LABELS).max(1) as f64;
        let (rx, ry) = if pw >= ph { (reach * pw / ph, reach) } else { (reach, reach * ph / pw) };
        let mut chart = ChartBuilder::on(&area)
            .margin(EIGEN_MARGIN)
            .x_label_area_size(EIGEN_X_LABELS)
            .y_label_area_size(EIGEN_Y_LABELS)
            .build_cartesian_2d(-rx..rx, -ry..ry)
            .map_err(e2s)?;
        let tick = |v: &f64| format!("{:.1}", if v.abs() < 1e-9 { 0.0 } else { *v });
        chart
            .configure_mesh()
            .x_desc("real axis")
            .y_desc("imaginary axis")
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .draw()
            .map_err(e2s)?;
        let circle: Vec<(f64, f64)> = (0..=360).map(|d| (d as f64).to_radians()).map(|t| (t.cos(), t.sin())).collect();
        chart
            .draw_series(LineSeries::new(circle, BLACK.mix(0.4)))
            .map_err(e2s)?
            .label("unit circle")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK.mix(0.4)));
        // The truth first, as large crosses in its group's colour, and the
        // runs' small dots over it: accurate estimates sit at the crosses'
        // centres without hiding them.
        for (s, (name, pts)) in self.truth.iter().enumerate() {
            if pts.is_empty() {
                continue;
            }
            let col = colour(s);
            chart
                .draw_series(pts.iter().map(|z| Cross::new((z[0], z[1]), 9, col.stroke_width(2))))
                .map_err(e2s)?
                .label(name.as_str())
                .legend(move |(x, y)| Cross::new((x + 5, y), 5, col.stroke_width(2)));
        }
        for (s, (name, pts)) in self.estimated.iter().enumerate() {
            let col = colour(s);
            chart
                .draw_series(
                    pts.iter()
                        .filter(|z| z[0].is_finite() && z[1].is_finite())
                        .map(|z| Circle::new((z[0], z[1]), 2, col.mix(0.7).filled())),
                )
                .map_err(e2s)?
                .label(name.as_str())
                .legend(move |(x, y)| Circle::new((x + 5, y), 3, col.filled()));
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        Ok(())
    }
}

/// How one series of [`Lines`] is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Style {
    /// Index into the palette.
    pub colour: usize,
    /// Dashed instead of solid.
    pub dashed: bool,
    /// Line width in pixels (0: markers only, no line).
    pub width: u32,
    /// A marker at every point.
    pub markers: bool,
}

impl Style {
    /// A solid line of colour `i`, 2 px, with markers.
    pub fn solid(i: usize) -> Self {
        Style { colour: i, dashed: false, width: 2, markers: true }
    }

    /// A thin dashed line of colour `i`, without markers (a spread's edges).
    pub fn dashed(i: usize) -> Self {
        Style { colour: i, dashed: true, width: 1, markers: false }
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
    /// How each series is drawn (empty: solid, in palette order, with
    /// markers if `markers`).
    pub styles: &'a [Style],
    /// Logarithmic x axis (values ≤ 0 are left out).
    pub log_x: bool,
    /// Logarithmic y axis (values ≤ 0 are left out).
    pub log_y: bool,
    /// Draw a marker at every point (for series without a style).
    pub markers: bool,
    /// The x axis counts whole things (a window, an index): whole ticks only.
    pub integer_x: bool,
    /// A vertical mark at x with its label (e.g. the chosen order).
    pub mark_x: Option<(f64, String)>,
}

impl Draw for Lines<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        let keep = |(x, y): &(f64, f64)| x.is_finite() && y.is_finite() && (!self.log_x || *x > 0.0) && (!self.log_y || *y > 0.0);
        let pts = || self.series.iter().flat_map(|(_, v)| v.iter().copied()).filter(keep);
        let (x0, x1) = finite_range(pts().map(|p| p.0), "x")?;
        let (y0, y1) = finite_range(pts().map(|p| p.1), "y")?;
        let pad = |lo: f64, hi: f64, log: bool| if log { (lo / 1.5, hi * 1.5) } else { (lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo)) };
        let (x0, x1) = if self.integer_x && !self.log_x { (x0 - 0.5, x1 + 0.5) } else { pad(x0, x1, self.log_x) };
        let (y0, y1) = pad(y0, y1, self.log_y);
        let mut builder = ChartBuilder::on(root);
        builder.caption(self.title, ("sans-serif", 20)).margin(12).x_label_area_size(40).y_label_area_size(60);
        let style = |s: usize| self.styles.get(s).copied().unwrap_or(Style { colour: s, dashed: false, width: 2, markers: self.markers });
        macro_rules! body {
            ($chart:expr) => {{
                let mut chart = $chart;
                let mut mesh = chart.configure_mesh();
                mesh.x_desc(self.x_label).y_desc(self.y_label);
                if self.integer_x {
                    mesh.x_labels(integer_labels(x1 - x0)).x_label_formatter(&integer_label);
                } else if self.log_x {
                    mesh.x_label_formatter(&log_label);
                }
                if self.log_y {
                    mesh.y_label_formatter(&log_label);
                }
                mesh.draw().map_err(e2s)?;
                if let Some((x, label)) = &self.mark_x {
                    let (x, grey) = (*x, RGBColor(90, 90, 90));
                    chart
                        .draw_series(DashedLineSeries::new(vec![(x, y0), (x, y1)], 6, 4, grey.stroke_width(1)))
                        .map_err(e2s)?
                        .label(label.as_str())
                        .legend(move |(px, py)| PathElement::new(vec![(px, py), (px + 16, py)], grey.stroke_width(1)));
                }
                for (s, (name, v)) in self.series.iter().enumerate() {
                    let st = style(s);
                    let col = colour(st.colour);
                    let line: Vec<(f64, f64)> = v.iter().copied().filter(keep).collect();
                    let width = st.width;
                    let legend = move |(x, y): (i32, i32)| PathElement::new(vec![(x, y), (x + 16, y)], col.stroke_width(width.max(1)));
                    if st.width == 0 {
                        chart
                            .draw_series(line.iter().map(|&p| Circle::new(p, 4, col.filled())))
                            .map_err(e2s)?
                            .label(name.as_str())
                            .legend(move |(x, y)| Circle::new((x + 8, y), 4, col.filled()));
                        continue;
                    }
                    if st.dashed {
                        chart
                            .draw_series(DashedLineSeries::new(line.clone(), 8, 5, col.stroke_width(st.width)))
                            .map_err(e2s)?
                            .label(name.as_str())
                            .legend(legend);
                    } else {
                        chart
                            .draw_series(LineSeries::new(line.clone(), col.stroke_width(st.width)))
                            .map_err(e2s)?
                            .label(name.as_str())
                            .legend(legend);
                    }
                    if st.markers {
                        chart.draw_series(line.iter().map(|&p| Circle::new(p, 3, col.filled()))).map_err(e2s)?;
                    }
                }
                if self.series.len() > 1 || self.mark_x.is_some() {
                    let frac = |v: f64, lo: f64, hi: f64, log: bool| {
                        if log {
                            (v.ln() - lo.ln()) / (hi.ln() - lo.ln())
                        } else {
                            (v - lo) / (hi - lo)
                        }
                    };
                    let corner = emptiest_corner(pts().map(|(x, y)| (frac(x, x0, x1, self.log_x), frac(y, y0, y1, self.log_y))));
                    legend(&mut chart, corner)?;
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

/// Bode magnitude (dB) over frequency: the estimates' spread (thin lines)
/// against the truth (dashed, drawn over them).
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
        let curve = |m: &[f64]| -> Vec<(f64, f64)> {
            self.frequency.iter().copied().zip(m.iter().copied()).filter(|p| p.1.is_finite()).map(|(f, v)| (f, v.max(y0 - 3.0))).collect()
        };
        let mut first = true;
        for m in self.estimates {
            let s = chart.draw_series(LineSeries::new(curve(m), est.mix(0.35))).map_err(e2s)?;
            if first {
                s.label(format!("identified ({} models)", self.estimates.len()))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], est.stroke_width(2)));
                first = false;
            }
        }
        // The truth dashed over the runs: an accurate run shows between
        // the dashes instead of hiding under a solid line.
        if let Some(t) = self.truth {
            chart
                .draw_series(DashedLineSeries::new(curve(t), 10, 6, BLACK.stroke_width(2)))
                .map_err(e2s)?
                .label("true (dashed)")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 6, y)], BLACK.stroke_width(2)));
        }
        legend(&mut chart, SeriesLabelPosition::LowerLeft)?;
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
