//! Plots of studies and models, as SVG or PNG files (plotters): VAF
//! histograms (thesis Fig. 3.4, 3.9), eigenvalue scatter against the true
//! eigenvalues (Fig. 3.3, 3.8, 4.3), Bode magnitude and phase at frozen scheduling with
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
use plotters::element::DashedPathElement;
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

/// Where a plot goes: a file (`.svg` or `.png`, by its extension) or an
/// SVG document appended to a string (for a page that inlines it).
pub enum Target<'a> {
    /// A file; the format follows the extension.
    File(&'a Path),
    /// An SVG document, appended to the string.
    Svg(&'a mut String),
}

impl<'a, P: AsRef<Path> + ?Sized> From<&'a P> for Target<'a> {
    fn from(path: &'a P) -> Self {
        Target::File(path.as_ref())
    }
}

impl<'a> From<&'a mut String> for Target<'a> {
    fn from(svg: &'a mut String) -> Self {
        Target::Svg(svg)
    }
}

fn render<'a>(target: impl Into<Target<'a>>, plot: &impl Draw) -> Result<()> {
    match target.into() {
        Target::File(path) => render_file(path, plot),
        Target::Svg(out) => {
            register_font();
            let label = Path::new("the inline plot");
            let mut text = String::new();
            finish_svg(label, SVGBackend::with_string(&mut text, plot.size()).into_drawing_area(), plot)?;
            out.push_str(&text);
            Ok(())
        }
    }
}

fn finish_svg<DB: DrawingBackend>(path: &Path, root: DrawingArea<DB, Shift>, plot: &impl Draw) -> Result<()> {
    root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
    plot.draw(&root).map_err(|e| plot_error(path, e))?;
    root.present().map_err(|e| plot_error(path, e))
}

fn render_file(path: &Path, plot: &impl Draw) -> Result<()> {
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
        finish_svg(path, root, plot)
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

/// Tick labels for a logarithmic axis over `lo`–`hi`, in one notation per
/// axis: plain numbers when the axis lies within 0.01–10⁴ ("0.05", "20",
/// "1000"), e-notation for every tick otherwise ("1e-7", "2e-5", "1e5"),
/// never the two mixed on one axis.
fn log_labeller(lo: f64, hi: f64) -> impl Fn(&f64) -> String {
    let plain = lo >= 0.999e-2 && hi <= 1.001e4;
    move |v: &f64| {
        if *v <= 0.0 || !v.is_finite() {
            return String::new();
        }
        if plain {
            return format!("{}", (v * 1e4).round() / 1e4);
        }
        let mut e = v.log10().floor();
        let mut mantissa = v / 10f64.powf(e);
        if mantissa >= 9.9995 {
            mantissa /= 10.0;
            e += 1.0;
        }
        if (mantissa - mantissa.round()).abs() < 1e-3 {
            format!("{}e{}", mantissa.round() as i64, e as i64)
        } else {
            format!("{mantissa:.1}e{}", e as i64)
        }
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
            // Room for the last tick's label ("100.00") at the right edge.
            .margin_right(36)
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
/// true ones, with the unit circle, on axes of equal scale (the circle is
/// round). The truth is drawn beneath as thin black crosses and the runs
/// over it as dots in their group's colour, so accurate estimates show at
/// the crosses' centres. Where the other local models' eigenvalues (A₂ …
/// A_m) sit within 0.6 of the plot's reach, a second panel zooms on them.
pub struct EigenScatter<'a> {
    /// Title above the plot.
    pub title: &'a str,
    /// Named groups of estimated eigenvalues as [re, im] (e.g. one per local model A_i).
    pub estimated: &'a [(String, Vec<[f64; 2]>)],
    /// The true eigenvalues per group, in the order of `estimated` (e.g. of
    /// the true A_i); empty if unknown.
    pub truth: &'a [(String, Vec<[f64; 2]>)],
}

/// Pixels of the eigenvalue plot's canvas (square), margin and label areas.
const EIGEN_SIZE: (u32, u32) = (720, 720);
/// With the zoom panel: two squares side by side.
const EIGEN_ZOOM_SIZE: (u32, u32) = (1360, 720);
const EIGEN_MARGIN: u32 = 12;
const EIGEN_X_LABELS: u32 = 40;
const EIGEN_Y_LABELS: u32 = 50;

impl EigenScatter<'_> {
    fn points(&self) -> impl Iterator<Item = &[f64; 2]> {
        self.estimated.iter().flat_map(|(_, v)| v.iter()).chain(self.truth.iter().flat_map(|(_, v)| v.iter()))
    }

    fn reach(&self) -> f64 {
        self.points().flat_map(|z| [z[0].abs(), z[1].abs()]).filter(|v| v.is_finite()).fold(1.0f64, f64::max).min(10.0) * 1.05
    }

    /// The zoom panel's half-width: the reach of groups 2 … m, when it is
    /// below 0.6 of the whole plot's (else no zoom).
    pub fn zoom(&self) -> Option<f64> {
        let rest = self.estimated.iter().skip(1).flat_map(|(_, v)| v.iter()).chain(self.truth.iter().skip(1).flat_map(|(_, v)| v.iter()));
        let inner = rest.flat_map(|z| [z[0].abs(), z[1].abs()]).filter(|v| v.is_finite()).fold(0.0f64, f64::max);
        (inner > 0.0 && inner * 1.15 < 0.6 * self.reach()).then_some(inner * 1.15)
    }

    /// One panel: the points within ±reach (equal scale), the unit circle
    /// where it shows.
    fn panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        reach: f64,
        caption: Option<&str>,
    ) -> std::result::Result<(), String> {
        let area = match caption {
            Some(c) => area.titled(c, ("sans-serif", 16)).map_err(e2s)?,
            None => area.clone(),
        };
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
        let decimals = if reach >= 0.5 { 1 } else { (-(reach / 5.0).log10()).ceil().max(1.0) as usize };
        let tick = move |v: &f64| format!("{:.decimals$}", if v.abs() < 1e-12 { 0.0 } else { *v });
        chart
            .configure_mesh()
            .x_desc("real axis")
            .y_desc("imaginary axis")
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .draw()
            .map_err(e2s)?;
        if reach > 0.9 {
            let circle: Vec<(f64, f64)> = (0..=360).map(|d| (d as f64).to_radians()).map(|t| (t.cos(), t.sin())).collect();
            chart
                .draw_series(LineSeries::new(circle, BLACK.mix(0.4)))
                .map_err(e2s)?
                .label("unit circle")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK.mix(0.4)));
        }
        let inside = |z: &&[f64; 2]| z[0].is_finite() && z[1].is_finite() && z[0].abs() <= rx && z[1].abs() <= ry;
        // The truth beneath, thin black crosses; one legend entry for all.
        let mut labelled = false;
        for (_, pts) in self.truth.iter() {
            let s =
                chart.draw_series(pts.iter().filter(inside).map(|z| Cross::new((z[0], z[1]), 7, BLACK.stroke_width(1)))).map_err(e2s)?;
            if !labelled && !pts.is_empty() {
                s.label("true").legend(|(x, y)| Cross::new((x + 5, y), 5, BLACK.stroke_width(1)));
                labelled = true;
            }
        }
        for (s, (name, pts)) in self.estimated.iter().enumerate() {
            let col = colour(s);
            chart
                .draw_series(pts.iter().filter(inside).map(|z| Circle::new((z[0], z[1]), 2, col.mix(0.7).filled())))
                .map_err(e2s)?
                .label(name.as_str())
                .legend(move |(x, y)| Circle::new((x + 5, y), 3, col.filled()));
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        Ok(())
    }
}

impl Draw for EigenScatter<'_> {
    fn size(&self) -> (u32, u32) {
        if self.zoom().is_some() {
            EIGEN_ZOOM_SIZE
        } else {
            EIGEN_SIZE
        }
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        let area = root.titled(self.title, ("sans-serif", 20)).map_err(e2s)?;
        match self.zoom() {
            None => self.panel(&area, self.reach(), None),
            Some(zoom) => {
                let (w, _) = area.dim_in_pixel();
                let (left, right) = area.split_horizontally(w / 2);
                self.panel(&left, self.reach(), Some("the whole plane"))?;
                self.panel(
                    &right,
                    zoom,
                    Some(&format!("zoom on A2 … A{}: |re|, |im| ≤ {zoom:.2}", self.estimated.len().max(self.truth.len()))),
                )
            }
        }
    }
}

/// How one series of [`Lines`] is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Style {
    /// Index into the palette.
    pub colour: usize,
    /// Dashed instead of solid.
    pub dashed: bool,
    /// Dotted instead of solid (short dots; wins over `dashed`).
    pub dotted: bool,
    /// Line width in pixels (0: markers only, no line).
    pub width: u32,
    /// A marker at every point.
    pub markers: bool,
}

impl Style {
    /// A solid line of colour `i`, 2 px, with markers.
    pub fn solid(i: usize) -> Self {
        Style { colour: i, dashed: false, dotted: false, width: 2, markers: true }
    }

    /// A dashed line of colour `i`, 1.5 px, without markers (a spread's lower edge).
    pub fn dashed(i: usize) -> Self {
        Style { colour: i, dashed: true, dotted: false, width: 2, markers: false }
    }

    /// A dotted line of colour `i`, without markers (a spread's upper edge,
    /// told from the dashed lower one).
    pub fn dotted(i: usize) -> Self {
        Style { colour: i, dashed: false, dotted: true, width: 2, markers: false }
    }
}

/// A line's pattern, for its legend sample.
#[derive(Clone, Copy)]
enum Pattern {
    Solid,
    Dashed,
    Dotted,
}

/// A legend's 20-pixel sample of a line in its pattern: one stroke, dashes
/// or dots, as the series is drawn.
fn legend_line(at: (i32, i32), pattern: Pattern, style: ShapeStyle) -> DashedPathElement<std::vec::IntoIter<(i32, i32)>, i32> {
    let (x, y) = at;
    let (dash, gap) = match pattern {
        Pattern::Solid => (20, 1),
        Pattern::Dashed => (7, 5),
        Pattern::Dotted => (2, 4),
    };
    DashedPathElement::new(vec![(x, y), (x + 20, y)], dash, gap, style)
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
        let style = |s: usize| {
            self.styles.get(s).copied().unwrap_or(Style { colour: s, dashed: false, dotted: false, width: 2, markers: self.markers })
        };
        macro_rules! body {
            ($chart:expr) => {{
                let mut chart = $chart;
                let mut mesh = chart.configure_mesh();
                mesh.x_desc(self.x_label).y_desc(self.y_label);
                let (x_log, y_log) = (log_labeller(x0, x1), log_labeller(y0, y1));
                if self.integer_x {
                    mesh.x_labels(integer_labels(x1 - x0)).x_label_formatter(&integer_label);
                } else if self.log_x {
                    mesh.x_label_formatter(&x_log);
                }
                if self.log_y {
                    mesh.y_label_formatter(&y_log);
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
                    // The legend's sample line in the series' own pattern.
                    let pattern = if st.dotted {
                        Pattern::Dotted
                    } else if st.dashed {
                        Pattern::Dashed
                    } else {
                        Pattern::Solid
                    };
                    let legend = move |(x, y): (i32, i32)| legend_line((x, y), pattern, col.stroke_width(width.max(1)));
                    if st.width == 0 {
                        chart
                            .draw_series(line.iter().map(|&p| Circle::new(p, 4, col.filled())))
                            .map_err(e2s)?
                            .label(name.as_str())
                            .legend(move |(x, y)| Circle::new((x + 8, y), 4, col.filled()));
                        continue;
                    }
                    if st.dotted {
                        chart
                            .draw_series(DashedLineSeries::new(line.clone(), 2, 4, col.stroke_width(st.width)))
                            .map_err(e2s)?
                            .label(name.as_str())
                            .legend(legend);
                    } else if st.dashed {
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

/// Bode magnitude (dB, above) and phase (degrees, below) over frequency:
/// the estimates' spread (thin lines) against the truth (dashed, drawn over
/// them).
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
    /// Phase in degrees (unwrapped along the frequency) of each estimate,
    /// in the order of `estimates`; empty for a magnitude-only plot.
    pub estimates_phase: &'a [Vec<f64>],
    /// Phase in degrees of the true system, if known.
    pub truth_phase: Option<&'a [f64]>,
}

/// The Bode plot's canvas: magnitude over phase.
const BODE_SIZE: (u32, u32) = (800, 820);

impl BodeSpread<'_> {
    /// One panel: the estimates' curves and the truth's, y from `lo` to `hi`.
    #[allow(clippy::too_many_arguments)]
    fn panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        estimates: &[Vec<f64>],
        truth: Option<&[f64]>,
        (lo, hi): (f64, f64),
        y_label: &str,
        x_label: &str,
        legend_at: SeriesLabelPosition,
    ) -> std::result::Result<(), String> {
        let nf = self.frequency.len();
        let (f0, f1) = (self.frequency[0], self.frequency[nf - 1]);
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d((f0..f1).log_scale(), lo..hi)
            .map_err(e2s)?;
        let x_ticks = log_labeller(f0, f1);
        chart.configure_mesh().x_desc(x_label).y_desc(y_label).x_label_formatter(&x_ticks).draw().map_err(e2s)?;
        let est = colour(0);
        let curve = |m: &[f64]| -> Vec<(f64, f64)> {
            self.frequency.iter().copied().zip(m.iter().copied()).filter(|p| p.1.is_finite()).map(|(f, v)| (f, v.clamp(lo, hi))).collect()
        };
        for (k, m) in estimates.iter().enumerate() {
            let s = chart.draw_series(LineSeries::new(curve(m), est.mix(0.35))).map_err(e2s)?;
            if k == 0 {
                s.label(format!("identified ({} models)", estimates.len()))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], est.stroke_width(2)));
            }
        }
        // The truth dashed over the runs: an accurate run shows between
        // the dashes instead of hiding under a solid line.
        if let Some(t) = truth {
            chart
                .draw_series(DashedLineSeries::new(curve(t), 10, 6, BLACK.stroke_width(2)))
                .map_err(e2s)?
                .label("true (dashed)")
                .legend(|(x, y)| legend_line((x, y), Pattern::Dashed, BLACK.stroke_width(2)));
        }
        legend(&mut chart, legend_at)
    }
}

impl Draw for BodeSpread<'_> {
    fn size(&self) -> (u32, u32) {
        if self.estimates_phase.is_empty() {
            SIZE
        } else {
            BODE_SIZE
        }
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        let nf = self.frequency.len();
        if nf < 2 || self.frequency.iter().any(|&w| !(w > 0.0 && w.is_finite())) {
            return Err("a Bode plot needs at least 2 positive, finite frequencies".into());
        }
        let lengths = self.estimates.iter().chain(self.estimates_phase).map(Vec::len);
        let truths = self.truth.iter().chain(self.truth_phase.iter()).map(|t| t.len());
        if let Some(bad) = lengths.chain(truths).find(|&len| len != nf) {
            return Err(format!("a Bode curve has {bad} points, the frequency grid {nf}"));
        }
        if !self.estimates_phase.is_empty() && self.estimates_phase.len() != self.estimates.len() {
            return Err(format!("{} phase curves for {} magnitude curves", self.estimates_phase.len(), self.estimates.len()));
        }
        let (y0, y1) = finite_range(self.estimates.iter().flatten().chain(self.truth.into_iter().flatten()).copied(), "magnitude")?;
        // A transmission zero (e.g. Tustin's at the Nyquist frequency) would
        // stretch the axis to −300 dB: show the top 100 dB.
        let y0 = y0.max(y1 - 100.0);
        let area = root.titled(self.title, ("sans-serif", 20)).map_err(e2s)?;
        if self.estimates_phase.is_empty() {
            return self.panel(
                &area,
                self.estimates,
                self.truth,
                (y0 - 3.0, y1 + 3.0),
                "magnitude (dB)",
                self.x_label,
                SeriesLabelPosition::LowerLeft,
            );
        }
        let (_, h) = area.dim_in_pixel();
        let (top, bottom) = area.split_vertically(h * 11 / 20);
        self.panel(&top, self.estimates, self.truth, (y0 - 3.0, y1 + 3.0), "magnitude (dB)", self.x_label, SeriesLabelPosition::UpperLeft)?;
        let (p0, p1) = finite_range(self.estimates_phase.iter().flatten().chain(self.truth_phase.into_iter().flatten()).copied(), "phase")?;
        let pad = 0.05 * (p1 - p0).max(10.0);
        self.panel(
            &bottom,
            self.estimates_phase,
            self.truth_phase,
            (p0 - pad, p1 + pad),
            "phase (degrees)",
            self.x_label,
            SeriesLabelPosition::LowerLeft,
        )
    }
}

/// Phases in degrees, unwrapped: each differs from the one before by less
/// than 180° (the angle of a continuous response sampled finely).
pub fn unwrap_degrees(radians: impl IntoIterator<Item = f64>) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::new();
    for r in radians {
        let mut d = r.to_degrees();
        if let Some(&last) = out.last() {
            d -= 360.0 * ((d - last) / 360.0).round();
        }
        out.push(d);
    }
    out
}

/// Writes a [`Histogram`] to a file (`.svg` or `.png`) or an SVG string.
pub fn histogram<'a>(out: impl Into<Target<'a>>, plot: &Histogram<'_>) -> Result<()> {
    render(out, plot)
}

/// Writes an [`EigenScatter`] to `path` (`.svg` or `.png`).
pub fn eigen_scatter<'a>(out: impl Into<Target<'a>>, plot: &EigenScatter<'_>) -> Result<()> {
    render(out, plot)
}

/// Writes [`Lines`] to a file (`.svg` or `.png`) or an SVG string.
pub fn lines<'a>(out: impl Into<Target<'a>>, plot: &Lines<'_>) -> Result<()> {
    render(out, plot)
}

/// Writes a [`BodeSpread`] to a file (`.svg` or `.png`) or an SVG string.
pub fn bode_spread<'a>(out: impl Into<Target<'a>>, plot: &BodeSpread<'_>) -> Result<()> {
    render(out, plot)
}

/// `n` frequencies spaced logarithmically from `lo` to `hi`.
pub fn log_grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let n = n.max(2);
    (0..n).map(|i| lo * (hi / lo).powf(i as f64 / (n - 1) as f64)).collect()
}
