//! Charts and pictures as PNG and SVG, drawn with `plotters`.
//!
//! Three kinds of figure, each a plain struct of owned data with public fields:
//!
//! * [`LineChart`]: several named [`Series`] (lines, markers or both), title, axis
//!   labels (put the unit in the label: `"Axial stress [MPa]"`), legend, optional log
//!   axes. For stress–strain curves, volumetric strain, broken bonds against strain,
//!   density against radius, error against wall time (with [`pareto_front`] drawn as
//!   a highlighted series).
//! * [`SectionPicture`]: discs (particles cut by a plane, at their radius to scale,
//!   equal axis scales) filled by a scalar through a [`Colormap`], with a colour bar
//!   and its label. For the vertical mid-section coloured by axial or lateral
//!   displacement.
//! * [`BondPicture`]: bonds projected on a plane as segments coloured by category
//!   (for example tension red, shear blue) over faint particles, with a legend.
//!
//! Each has `save_png(path)`, `save_svg(path)` and `save(stem)` (both, as
//! `stem.png` and `stem.svg`). Files are written with
//! [`write_atomic`](crate::atomic::write_atomic). The PNG is rendered in memory
//! (RGB, 8 bit) and encoded with the `png` crate.
//!
//! # Fonts
//!
//! Text needs no system font: DejaVu Sans (`assets/fonts/DejaVuSans.ttf`, licence
//! beside it) is compiled into the binary with `include_bytes!` and registered with
//! plotters' `ab_glyph` backend under the families `sans-serif`, `serif` and
//! `monospace` the first time a figure is saved ([`register_fonts`] does it by hand;
//! calling it again is free). plotters is used without its `ttf`/`font-kit` features,
//! so no fontconfig is needed. In SVG the text stays text (`font-family="sans-serif"`),
//! so a viewer uses its own sans-serif font; the layout was measured with DejaVu Sans.
//!
//! Values are drawn as given: convert to the report's units (MPa, mm, µε) before
//! building a figure. Non-finite points (and non-positive ones on a log axis) are
//! skipped.
//!
//! Not here: 3-D views (use the VTK files in ParaView), animations, any computation of
//! what is plotted beyond [`pareto_front`].

use std::io;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, ValueFormatter};
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use crate::atomic::write_atomic;

/// DejaVu Sans, shipped in `assets/fonts/` (see `LICENSE-DejaVu.txt` there).
pub(crate) static FONT_REGULAR: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/fonts/DejaVuSans.ttf"
));

static FONTS: Once = Once::new();

/// Registers the shipped font with plotters (idempotent; done by every `save_*`).
pub fn register_fonts() {
    FONTS.call_once(|| {
        for family in ["sans-serif", "serif", "monospace"] {
            let ok = register_font(family, FontStyle::Normal, FONT_REGULAR).is_ok();
            assert!(ok, "the shipped DejaVu Sans font failed to parse");
        }
    });
}

/// An sRGB colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    /// Tension failures.
    pub const RED: Rgb = Rgb(214, 39, 40);
    /// Shear failures.
    pub const BLUE: Rgb = Rgb(31, 119, 180);
    /// Neutral.
    pub const GREY: Rgb = Rgb(127, 127, 127);
    /// Black.
    pub const BLACK: Rgb = Rgb(0, 0, 0);

    fn to_plotters(self) -> RGBColor {
        RGBColor(self.0, self.1, self.2)
    }
}

/// Colours given to series without one, in order (Tableau 10).
pub const PALETTE: [Rgb; 10] = [
    Rgb(31, 119, 180),
    Rgb(214, 39, 40),
    Rgb(44, 160, 44),
    Rgb(255, 127, 14),
    Rgb(148, 103, 189),
    Rgb(140, 86, 75),
    Rgb(227, 119, 194),
    Rgb(127, 127, 127),
    Rgb(188, 189, 34),
    Rgb(23, 190, 207),
];

// ---------------------------------------------------------------------------------
// Colour maps
// ---------------------------------------------------------------------------------

/// A map from a value in `[0, 1]` to a colour.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Colormap {
    /// Perceptually uniform, dark blue → green → yellow (matplotlib's viridis).
    /// For magnitudes.
    #[default]
    Viridis,
    /// Diverging blue → white → red (ColorBrewer RdBu, reversed). For signed values:
    /// the default range is symmetric about 0, so 0 is white.
    Diverging,
}

const VIRIDIS: [Rgb; 9] = [
    Rgb(68, 1, 84),
    Rgb(72, 40, 120),
    Rgb(62, 73, 137),
    Rgb(49, 104, 142),
    Rgb(38, 130, 142),
    Rgb(31, 158, 137),
    Rgb(53, 183, 121),
    Rgb(110, 206, 88),
    Rgb(253, 231, 37),
];

const RDBU_R: [Rgb; 11] = [
    Rgb(5, 48, 97),
    Rgb(33, 102, 172),
    Rgb(67, 147, 195),
    Rgb(146, 197, 222),
    Rgb(209, 229, 240),
    Rgb(247, 247, 247),
    Rgb(253, 219, 199),
    Rgb(244, 165, 130),
    Rgb(214, 96, 77),
    Rgb(178, 24, 43),
    Rgb(103, 0, 31),
];

impl Colormap {
    /// The colour at `t` (clamped to `[0, 1]`; NaN gives the middle colour).
    pub fn color(self, t: f64) -> Rgb {
        let stops: &[Rgb] = match self {
            Colormap::Viridis => &VIRIDIS,
            Colormap::Diverging => &RDBU_R,
        };
        let t = if t.is_nan() { 0.5 } else { t.clamp(0.0, 1.0) };
        let s = t * (stops.len() - 1) as f64;
        let i = (s.floor() as usize).min(stops.len() - 2);
        let f = s - i as f64;
        let (a, b) = (stops[i], stops[i + 1]);
        let mix = |p: u8, q: u8| (p as f64 + (q as f64 - p as f64) * f).round() as u8;
        Rgb(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
    }

    /// The default value range for `values`: from the 1st to the 99th percentile for
    /// viridis, ±(the larger of their magnitudes) for the diverging map; values beyond
    /// take the end colours. Percentiles, not min..max, so a few loose particles (a
    /// fractured specimen sheds some) do not wash the rest of the picture into one
    /// colour. Never empty.
    pub fn auto_range(self, values: &[f64]) -> (f64, f64) {
        let mut v: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        if v.is_empty() {
            return (0.0, 1.0);
        }
        v.sort_by(f64::total_cmp);
        let last = (v.len() - 1) as f64;
        let lo = v[(0.01 * last).floor() as usize];
        let hi = v[(0.99 * last).ceil() as usize];
        let (lo, hi) = match self {
            Colormap::Viridis => (lo, hi),
            Colormap::Diverging => {
                let m = lo.abs().max(hi.abs());
                (-m, m)
            }
        };
        widen(lo, hi)
    }
}

fn widen(lo: f64, hi: f64) -> (f64, f64) {
    if hi > lo {
        (lo, hi)
    } else {
        let d = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        (lo - d, hi + d)
    }
}

// ---------------------------------------------------------------------------------
// Line charts
// ---------------------------------------------------------------------------------

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mark {
    /// A polyline through the points, in the given order.
    Line,
    /// A filled circle at each point.
    Points,
    /// Both.
    LinePoints,
}

/// One named series of `(x, y)` points.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// The points, drawn in order.
    pub points: Vec<(f64, f64)>,
    /// Line, markers or both.
    pub mark: Mark,
    /// Colour; `None` takes the next from [`PALETTE`].
    pub color: Option<Rgb>,
    /// Line width in pixels (marker radius is `width + 2`).
    pub width: u32,
}

impl Series {
    /// A line series.
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            mark: Mark::Line,
            color: None,
            width: 2,
        }
    }
    /// A scatter series (markers only).
    pub fn scatter(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            mark: Mark::Points,
            width: 1,
            ..Self::line(name, points)
        }
    }
    /// A line with markers (for a highlighted Pareto front, say).
    pub fn line_points(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            mark: Mark::LinePoints,
            width: 3,
            ..Self::line(name, points)
        }
    }
    /// Sets the colour.
    pub fn color(mut self, c: Rgb) -> Self {
        self.color = Some(c);
        self
    }
    /// Sets the line width in pixels.
    pub fn width(mut self, w: u32) -> Self {
        self.width = w.max(1);
        self
    }
}

/// Where the legend goes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum LegendPos {
    /// Upper right corner of the plot.
    #[default]
    UpperRight,
    /// Upper left.
    UpperLeft,
    /// Lower right.
    LowerRight,
    /// Lower left.
    LowerLeft,
    /// No legend.
    None,
}

/// A 2-D chart of named series.
#[derive(Debug, Clone, PartialEq)]
pub struct LineChart {
    /// Title above the chart.
    pub title: String,
    /// x axis label, with unit.
    pub x_label: String,
    /// y axis label, with unit.
    pub y_label: String,
    /// The series, drawn in order (later ones on top).
    pub series: Vec<Series>,
    /// Logarithmic x axis.
    pub x_log: bool,
    /// Logarithmic y axis.
    pub y_log: bool,
    /// Fixed x range; `None` fits the data.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range; `None` fits the data.
    pub y_range: Option<(f64, f64)>,
    /// Legend position.
    pub legend: LegendPos,
    /// Size in pixels (also the SVG's size).
    pub size: (u32, u32),
}

impl LineChart {
    /// An empty chart of 1000 × 700 pixels with linear axes.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            x_log: false,
            y_log: false,
            x_range: None,
            y_range: None,
            legend: LegendPos::UpperRight,
            size: (1000, 700),
        }
    }
    /// Adds a series.
    pub fn with(mut self, s: Series) -> Self {
        self.series.push(s);
        self
    }
    /// Sets logarithmic axes.
    pub fn log_axes(mut self, x_log: bool, y_log: bool) -> Self {
        self.x_log = x_log;
        self.y_log = y_log;
        self
    }

    fn usable(&self, p: (f64, f64)) -> bool {
        p.0.is_finite()
            && p.1.is_finite()
            && (!self.x_log || p.0 > 0.0)
            && (!self.y_log || p.1 > 0.0)
    }

    fn data_range(&self, axis: usize, log: bool) -> (f64, f64) {
        let vals = self
            .series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|p| self.usable(**p))
            .map(|p| if axis == 0 { p.0 } else { p.1 });
        let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
        if lo > hi {
            return if log { (1.0, 10.0) } else { (0.0, 1.0) };
        }
        if log {
            let (lo, hi) = if hi > lo {
                (lo, hi)
            } else {
                (lo / 2.0, hi * 2.0)
            };
            let f = (hi / lo).powf(0.04);
            (lo / f, hi * f)
        } else {
            let (lo, hi) = widen(lo, hi);
            let pad = 0.04 * (hi - lo);
            (lo - pad, hi + pad)
        }
    }

    fn draw_on<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> io::Result<()> {
        let xr = self
            .x_range
            .unwrap_or_else(|| self.data_range(0, self.x_log));
        let yr = self
            .y_range
            .unwrap_or_else(|| self.data_range(1, self.y_log));
        let xs = Axis::new(xr.0, xr.1, self.x_log);
        let ys = Axis::new(yr.0, yr.1, self.y_log);
        root.fill(&WHITE).map_err(plot_err)?;
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", TITLE_PX))
            .margin(MARGIN_PX)
            .x_label_area_size(X_LABEL_AREA_PX)
            .y_label_area_size(Y_LABEL_AREA_PX)
            .build_cartesian_2d(xs, ys)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", LABEL_PX))
            .axis_desc_style(("sans-serif", DESC_PX))
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(205, 205, 205))
            .draw()
            .map_err(plot_err)?;

        let mut next = 0;
        for s in &self.series {
            let color = s
                .color
                .unwrap_or_else(|| {
                    let c = PALETTE[next % PALETTE.len()];
                    next += 1;
                    c
                })
                .to_plotters();
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|p| self.usable(*p))
                .collect();
            let line = ShapeStyle::from(color).stroke_width(s.width);
            let fill = ShapeStyle::from(color).filled();
            let r = s.width + 2;
            if matches!(s.mark, Mark::Line | Mark::LinePoints) {
                chart
                    .draw_series(LineSeries::new(pts.iter().copied(), line))
                    .map_err(plot_err)?;
            }
            if matches!(s.mark, Mark::Points | Mark::LinePoints) {
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, r, fill)))
                    .map_err(plot_err)?;
            }
            // An empty series carries the legend entry, drawn the way the series is.
            let none = ShapeStyle::from(TRANSPARENT);
            let (lline, lfill) = match s.mark {
                Mark::Line => (line, none),
                Mark::Points => (none, fill),
                Mark::LinePoints => (line, fill),
            };
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), u32>>())
                .map_err(plot_err)?
                .label(&s.name)
                .legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(0, 0), (24, 0)], lline)
                        + Circle::new((12, 0), r, lfill)
                });
        }
        if let Some(pos) = legend_position(self.legend) {
            chart
                .configure_series_labels()
                .position(pos)
                .label_font(("sans-serif", LABEL_PX))
                .background_style(WHITE.mix(0.85))
                .border_style(RGBColor(160, 160, 160))
                .draw()
                .map_err(plot_err)?;
        }
        root.present().map_err(plot_err)
    }
}

fn legend_position(p: LegendPos) -> Option<SeriesLabelPosition> {
    match p {
        LegendPos::UpperRight => Some(SeriesLabelPosition::UpperRight),
        LegendPos::UpperLeft => Some(SeriesLabelPosition::UpperLeft),
        LegendPos::LowerRight => Some(SeriesLabelPosition::LowerRight),
        LegendPos::LowerLeft => Some(SeriesLabelPosition::LowerLeft),
        LegendPos::None => None,
    }
}

/// The points not dominated by another when both coordinates are to be small (for
/// error against wall time): sorted by x, y strictly decreasing. Non-finite points
/// are ignored.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut p: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|q| q.0.is_finite() && q.1.is_finite())
        .collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut front: Vec<(f64, f64)> = Vec::new();
    for q in p {
        if front.last().is_none_or(|l| q.1 < l.1) {
            front.push(q);
        }
    }
    front
}

/// One axis: a linear or logarithmic map from values to pixels, with its own ticks
/// and tick labels (plotters' defaults print `300.0` and crowd log axes).
#[derive(Debug, Clone, PartialEq)]
struct Axis {
    lo: f64,
    hi: f64,
    log: bool,
    ticks: Ticks,
    prefix: &'static str,
}

impl Axis {
    fn new(lo: f64, hi: f64, log: bool) -> Self {
        let log = log && lo > 0.0 && hi > 0.0;
        Self {
            lo,
            hi,
            log,
            ticks: Ticks::new(lo, hi, log),
            prefix: "",
        }
    }
    /// Text put before every tick label (a space keeps a minus sign clear of a tick).
    fn label_prefix(mut self, p: &'static str) -> Self {
        self.prefix = p;
        self
    }
    fn fraction(&self, v: f64) -> f64 {
        if self.log {
            (v.ln() - self.lo.ln()) / (self.hi.ln() - self.lo.ln())
        } else {
            (v - self.lo) / (self.hi - self.lo)
        }
    }
}

impl Ranged for Axis {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let t = self.fraction(*v);
        let px = limit.0 as f64 + (limit.1 - limit.0) as f64 * t;
        if px.is_nan() {
            limit.0
        } else {
            px.round() as i32
        }
    }
    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.ticks.light.clone()
        } else {
            self.ticks.bold.clone()
        }
    }
    fn range(&self) -> Range<f64> {
        self.lo..self.hi
    }
}

impl ValueFormatter<f64> for Axis {
    fn format_ext(&self, v: &f64) -> String {
        format!("{}{}", self.prefix, self.ticks.label(*v))
    }
}

/// Tick positions (bold: labelled, light: grid only) and how to label them.
#[derive(Debug, Clone, PartialEq)]
struct Ticks {
    bold: Vec<f64>,
    light: Vec<f64>,
    /// Spacing of the bold ticks on a linear axis; `None` on a log axis.
    step: Option<f64>,
    /// Largest magnitude on the axis.
    amax: f64,
}

impl Ticks {
    fn new(lo: f64, hi: f64, log: bool) -> Self {
        let (lo, hi) = (lo.min(hi), lo.max(hi));
        let amax = lo.abs().max(hi.abs());
        if log && lo > 0.0 {
            return Self::log(lo, hi, amax);
        }
        let span = hi - lo;
        let raw = span / 7.0;
        let mag = 10f64.powf(raw.log10().floor());
        let m = raw / mag;
        let (unit, minor) = if m < 1.5 {
            (1.0, 5.0)
        } else if m < 3.5 {
            (2.0, 4.0)
        } else if m < 7.5 {
            (5.0, 5.0)
        } else {
            (10.0, 5.0)
        };
        let step = unit * mag;
        let multiples = |d: f64| -> Vec<f64> {
            let (k0, k1) = ((lo / d).ceil() as i64, (hi / d).floor() as i64);
            (k0..=k1)
                .map(|k| {
                    let v = k as f64 * d;
                    if v.abs() < d * 1e-9 { 0.0 } else { v }
                })
                .collect()
        };
        Self {
            bold: multiples(step),
            light: multiples(step / minor),
            step: Some(step),
            amax,
        }
    }

    fn log(lo: f64, hi: f64, amax: f64) -> Self {
        let (k0, k1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
        let within = |v: &f64| *v >= lo * (1.0 - 1e-12) && *v <= hi * (1.0 + 1e-12);
        // Decades only on a wide axis (every n-th past ten), 1-2-5 on a narrow one,
        // every integer mantissa within a single decade.
        let span = (hi / lo).log10();
        let every = ((k1 - k0) / 10).max(1);
        let mants: &[f64] = if span < 1.0 {
            &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]
        } else if span < 2.5 {
            &[1.0, 2.0, 5.0]
        } else {
            &[1.0]
        };
        let bold = (k0..=k1)
            .filter(|k| span < 2.5 || k.rem_euclid(every) == 0)
            .flat_map(|k| mants.iter().map(move |m| m * 10f64.powi(k)))
            .filter(within)
            .collect();
        let light = (k0..=k1)
            .flat_map(|k| (1..10).map(move |m| m as f64 * 10f64.powi(k)))
            .filter(within)
            .collect();
        Self {
            bold,
            light,
            step: None,
            amax,
        }
    }

    fn label(&self, v: f64) -> String {
        let Some(step) = self.step else {
            return fmt_tick(v);
        };
        if v == 0.0 {
            return "0".into();
        }
        let step_exp = step.log10().floor() as i32;
        if self.amax >= 1e5 || self.amax < 1e-3 {
            let e = self.amax.log10().floor() as i32;
            let digits = (e - step_exp).max(0) as usize;
            let s = format!("{v:.digits$e}");
            let (m, e) = s.split_once('e').expect("exponent form");
            let m = if m.contains('.') {
                m.trim_end_matches('0').trim_end_matches('.')
            } else {
                m
            };
            format!("{m}e{e}")
        } else {
            let decimals = (-step_exp).max(0) as usize;
            format!("{v:.decimals$}")
        }
    }
}

/// Tick text: plain decimals for 1e-3 ≤ |v| < 1e5, else `1e-4`, `2.5e6`.
fn fmt_tick(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".into()
    } else if (1e-3..1e5).contains(&a) {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_owned()
    } else {
        let s = format!("{v:.2e}");
        let (m, e) = s.split_once('e').expect("exponent form");
        let m = m.trim_end_matches('0').trim_end_matches('.');
        format!("{m}e{e}")
    }
}

// ---------------------------------------------------------------------------------
// Pictures of a plane: discs and segments with equal axis scales
// ---------------------------------------------------------------------------------

/// A particle cut by (or projected on) the picture's plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    /// Horizontal coordinate of the centre.
    pub x: f64,
    /// Vertical coordinate of the centre.
    pub y: f64,
    /// Radius, in the same unit.
    pub r: f64,
}

/// Particles of a slice as filled discs coloured by a scalar, with a colour bar.
#[derive(Debug, Clone, PartialEq)]
pub struct SectionPicture {
    /// Title.
    pub title: String,
    /// Horizontal axis label, with unit (`"x [mm]"`).
    pub x_label: String,
    /// Vertical axis label, with unit (`"z [mm]"`).
    pub y_label: String,
    /// The discs.
    pub discs: Vec<Disc>,
    /// One value per disc.
    pub values: Vec<f64>,
    /// Colour map.
    pub colormap: Colormap,
    /// Value range of the colour bar; `None` is [`Colormap::auto_range`].
    pub range: Option<(f64, f64)>,
    /// Colour bar label, with unit (`"axial displacement [mm]"`).
    pub colorbar_label: String,
    /// Size in pixels.
    pub size: (u32, u32),
}

impl SectionPicture {
    /// A picture of 900 × 1000 pixels with the given discs and values.
    pub fn new(
        title: impl Into<String>,
        discs: Vec<Disc>,
        values: Vec<f64>,
        colormap: Colormap,
        colorbar_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: "x".into(),
            y_label: "z".into(),
            discs,
            values,
            colormap,
            range: None,
            colorbar_label: colorbar_label.into(),
            size: (900, 1000),
        }
    }
    /// Sets the axis labels.
    pub fn labels(mut self, x: impl Into<String>, y: impl Into<String>) -> Self {
        self.x_label = x.into();
        self.y_label = y.into();
        self
    }

    fn draw_on<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> io::Result<()> {
        if self.discs.len() != self.values.len() {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!(
                    "{} discs but {} values",
                    self.discs.len(),
                    self.values.len()
                ),
            ));
        }
        root.fill(&WHITE).map_err(plot_err)?;
        let body = root
            .titled(&self.title, ("sans-serif", TITLE_PX))
            .map_err(plot_err)?;
        let (w, _) = body.dim_in_pixel();
        let (main, bar) = body.split_horizontally(w.saturating_sub(COLORBAR_PX));
        let (lo, hi) = self
            .range
            .map(|(a, b)| widen(a.min(b), a.max(b)))
            .unwrap_or_else(|| self.colormap.auto_range(&self.values));

        let (mut chart, ppu) = plane_chart(&main, &self.discs, &[], &self.x_label, &self.y_label)?;
        let outline = RGBColor(40, 40, 40).mix(0.35);
        chart
            .draw_series(self.discs.iter().zip(&self.values).map(|(d, &v)| {
                let c = self.colormap.color((v - lo) / (hi - lo)).to_plotters();
                let r = px_radius(d.r, ppu);
                EmptyElement::at((d.x, d.y))
                    + Circle::new((0, 0), r, c.filled())
                    + Circle::new((0, 0), r, ShapeStyle::from(outline).stroke_width(1))
            }))
            .map_err(plot_err)?;

        // Colour bar: a column of 256 rectangles with value ticks on its right.
        let bar_axis = Axis::new(lo, hi, false).label_prefix(" ");
        let mut cb = ChartBuilder::on(&bar)
            .margin_top(MARGIN_PX)
            .margin_bottom(MARGIN_PX + X_LABEL_AREA_PX)
            .margin_left(10)
            .margin_right(MARGIN_PX)
            .right_y_label_area_size(COLORBAR_PX - 60)
            .build_cartesian_2d(0.0..1.0, bar_axis)
            .map_err(plot_err)?;
        let n = 256;
        cb.draw_series((0..n).map(|i| {
            let a = lo + (hi - lo) * i as f64 / n as f64;
            let b = lo + (hi - lo) * (i + 1) as f64 / n as f64;
            let c = self
                .colormap
                .color((i as f64 + 0.5) / n as f64)
                .to_plotters();
            Rectangle::new([(0.0, a), (1.0, b)], c.filled())
        }))
        .map_err(plot_err)?;
        cb.draw_series(std::iter::once(Rectangle::new(
            [(0.0, lo), (1.0, hi)],
            ShapeStyle::from(BLACK).stroke_width(1),
        )))
        .map_err(plot_err)?;
        cb.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc(&self.colorbar_label)
            .label_style(("sans-serif", LABEL_PX))
            .axis_desc_style(("sans-serif", DESC_PX))
            .draw()
            .map_err(plot_err)?;
        root.present().map_err(plot_err)
    }
}

/// One category of bonds in a [`BondPicture`].
#[derive(Debug, Clone, PartialEq)]
pub struct BondCategory {
    /// Legend text.
    pub name: String,
    /// Segment colour.
    pub color: Rgb,
}

/// A bond projected on the picture's plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// One end.
    pub a: (f64, f64),
    /// The other end.
    pub b: (f64, f64),
    /// Index into [`BondPicture::categories`].
    pub category: usize,
}

/// Bonds as coloured segments over faint particles, with a legend.
#[derive(Debug, Clone, PartialEq)]
pub struct BondPicture {
    /// Title.
    pub title: String,
    /// Horizontal axis label, with unit.
    pub x_label: String,
    /// Vertical axis label, with unit.
    pub y_label: String,
    /// Particles, drawn faint under the bonds.
    pub discs: Vec<Disc>,
    /// The bonds.
    pub segments: Vec<Segment>,
    /// The categories; segments are drawn category by category, in this order.
    pub categories: Vec<BondCategory>,
    /// Append the number of segments to each legend entry.
    pub show_counts: bool,
    /// Segment width in pixels.
    pub line_width: u32,
    /// Size in pixels.
    pub size: (u32, u32),
}

impl BondPicture {
    /// A picture of 900 × 1000 pixels with tension (red) and shear (blue) categories
    /// (indices 0 and 1).
    pub fn new(title: impl Into<String>, discs: Vec<Disc>, segments: Vec<Segment>) -> Self {
        Self {
            title: title.into(),
            x_label: "x".into(),
            y_label: "z".into(),
            discs,
            segments,
            categories: vec![
                BondCategory {
                    name: "broken in tension".into(),
                    color: Rgb::RED,
                },
                BondCategory {
                    name: "broken in shear".into(),
                    color: Rgb::BLUE,
                },
            ],
            show_counts: true,
            line_width: 2,
            size: (900, 1000),
        }
    }
    /// Sets the axis labels.
    pub fn labels(mut self, x: impl Into<String>, y: impl Into<String>) -> Self {
        self.x_label = x.into();
        self.y_label = y.into();
        self
    }

    fn draw_on<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> io::Result<()> {
        if let Some(s) = self
            .segments
            .iter()
            .find(|s| s.category >= self.categories.len())
        {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!(
                    "segment category {} but {} categories",
                    s.category,
                    self.categories.len()
                ),
            ));
        }
        root.fill(&WHITE).map_err(plot_err)?;
        let body = root
            .titled(&self.title, ("sans-serif", TITLE_PX))
            .map_err(plot_err)?;
        let ends: Vec<(f64, f64)> = self.segments.iter().flat_map(|s| [s.a, s.b]).collect();
        let (mut chart, ppu) =
            plane_chart(&body, &self.discs, &ends, &self.x_label, &self.y_label)?;
        let faint = RGBColor(200, 200, 200).mix(0.6);
        let edge = RGBColor(150, 150, 150).mix(0.5);
        chart
            .draw_series(self.discs.iter().map(|d| {
                let r = px_radius(d.r, ppu);
                EmptyElement::at((d.x, d.y))
                    + Circle::new((0, 0), r, faint.filled())
                    + Circle::new((0, 0), r, ShapeStyle::from(edge).stroke_width(1))
            }))
            .map_err(plot_err)?;
        for (k, cat) in self.categories.iter().enumerate() {
            let style = ShapeStyle::from(cat.color.to_plotters()).stroke_width(self.line_width);
            let segs: Vec<&Segment> = self.segments.iter().filter(|s| s.category == k).collect();
            let name = if self.show_counts {
                format!("{} ({})", cat.name, segs.len())
            } else {
                cat.name.clone()
            };
            chart
                .draw_series(segs.iter().map(|s| PathElement::new(vec![s.a, s.b], style)))
                .map_err(plot_err)?
                .label(name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], style.stroke_width(4))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font(("sans-serif", LABEL_PX))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .draw()
            .map_err(plot_err)?;
        root.present().map_err(plot_err)
    }
}

type PlaneChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<Axis, Axis>>;

/// A chart over `area` whose two axes have the same scale and that holds every disc
/// (with its radius) and every extra point; returns it with its pixels per unit.
fn plane_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    discs: &[Disc],
    extra: &[(f64, f64)],
    x_label: &str,
    y_label: &str,
) -> io::Result<(PlaneChart<'a, DB>, f64)> {
    let mut b = [
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    let mut grow = |x: f64, y: f64, r: f64| {
        if x.is_finite() && y.is_finite() && r.is_finite() {
            b = [
                b[0].min(x - r),
                b[1].max(x + r),
                b[2].min(y - r),
                b[3].max(y + r),
            ];
        }
    };
    discs.iter().for_each(|d| grow(d.x, d.y, d.r.abs()));
    extra.iter().for_each(|p| grow(p.0, p.1, 0.0));
    if b[0] > b[1] {
        b = [0.0, 1.0, 0.0, 1.0];
    }
    let (x0, x1) = widen(b[0], b[1]);
    let (y0, y1) = widen(b[2], b[3]);
    let pad = 0.03 * (x1 - x0).max(y1 - y0);
    let (x0, x1, y0, y1) = (x0 - pad, x1 + pad, y0 - pad, y1 + pad);

    let builder = || {
        let mut cb = ChartBuilder::on(area);
        cb.margin(MARGIN_PX)
            .x_label_area_size(X_LABEL_AREA_PX)
            .y_label_area_size(Y_LABEL_AREA_PX);
        cb
    };
    // A first chart only to learn the plotting area's size (building draws nothing).
    let (pw, ph) = builder()
        .build_cartesian_2d(0.0..1.0, 0.0..1.0)
        .map_err(plot_err)?
        .plotting_area()
        .dim_in_pixel();
    let (pw, ph) = (pw.max(1) as f64, ph.max(1) as f64);
    let ppu = (pw / (x1 - x0)).min(ph / (y1 - y0));
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let (hx, hy) = (pw / ppu / 2.0, ph / ppu / 2.0);
    let mut chart = builder()
        .build_cartesian_2d(
            Axis::new(cx - hx, cx + hx, false),
            Axis::new(cy - hy, cy + hy, false),
        )
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", LABEL_PX))
        .axis_desc_style(("sans-serif", DESC_PX))
        .draw()
        .map_err(plot_err)?;
    Ok((chart, ppu))
}

fn px_radius(r: f64, ppu: f64) -> u32 {
    (r * ppu).round().max(1.0) as u32
}

// ---------------------------------------------------------------------------------
// Rendering and saving
// ---------------------------------------------------------------------------------

const TITLE_PX: u32 = 28;
const DESC_PX: u32 = 20;
const LABEL_PX: u32 = 16;
const MARGIN_PX: u32 = 18;
const X_LABEL_AREA_PX: u32 = 60;
const Y_LABEL_AREA_PX: u32 = 90;
const COLORBAR_PX: u32 = 170;

fn plot_err<E: std::fmt::Debug>(e: E) -> io::Error {
    io::Error::other(format!("plotting failed: {e:?}"))
}

trait Figure {
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> io::Result<()>;
}

fn png_bytes<F: Figure>(fig: &F) -> io::Result<Vec<u8>> {
    register_fonts();
    let (w, h) = fig.size();
    let mut rgb = vec![255u8; w as usize * h as usize * 3];
    {
        let root = super::raster::TextBitmap(BitMapBackend::with_buffer(&mut rgb, (w, h)))
            .into_drawing_area();
        fig.draw(&root)?;
    }
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header().map_err(io::Error::other)?;
    writer.write_image_data(&rgb).map_err(io::Error::other)?;
    writer.finish().map_err(io::Error::other)?;
    Ok(out)
}

fn svg_string<F: Figure>(fig: &F) -> io::Result<String> {
    register_fonts();
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, fig.size()).into_drawing_area();
        fig.draw(&root)?;
    }
    Ok(s)
}

macro_rules! figure {
    ($t:ty) => {
        impl Figure for $t {
            fn size(&self) -> (u32, u32) {
                (self.size.0.max(64), self.size.1.max(64))
            }
            fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> io::Result<()> {
                self.draw_on(root)
            }
        }

        impl $t {
            /// Renders the figure as PNG and writes it atomically to `path`.
            pub fn save_png(&self, path: impl AsRef<Path>) -> io::Result<()> {
                write_atomic(path, &png_bytes(self)?)
            }
            /// Renders the figure as SVG and writes it atomically to `path`.
            pub fn save_svg(&self, path: impl AsRef<Path>) -> io::Result<()> {
                write_atomic(path, svg_string(self)?.as_bytes())
            }
            /// Writes `stem.png` and `stem.svg`; returns their paths.
            pub fn save(&self, stem: impl AsRef<Path>) -> io::Result<[PathBuf; 2]> {
                let stem = stem.as_ref();
                let png = with_ext(stem, "png");
                let svg = with_ext(stem, "svg");
                self.save_png(&png)?;
                self.save_svg(&svg)?;
                Ok([png, svg])
            }
            /// The PNG file's bytes, without writing anything.
            pub fn png_bytes(&self) -> io::Result<Vec<u8>> {
                png_bytes(self)
            }
            /// The SVG document, without writing anything.
            pub fn svg_string(&self) -> io::Result<String> {
                svg_string(self)
            }
        }
    };
}

figure!(LineChart);
figure!(SectionPicture);
figure!(BondPicture);

/// `stem` + `.ext`, keeping any dots already in the stem's name.
fn with_ext(stem: &Path, ext: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pareto_front_keeps_only_non_dominated_points() {
        let pts = [
            (1.0, 5.0),
            (2.0, 3.0),
            (2.5, 4.0),
            (3.0, 1.0),
            (0.5, 9.0),
            (4.0, 1.0),
        ];
        assert_eq!(
            pareto_front(&pts),
            vec![(0.5, 9.0), (1.0, 5.0), (2.0, 3.0), (3.0, 1.0)]
        );
    }

    #[test]
    fn colormaps_hit_their_ends_and_diverging_is_white_at_zero() {
        assert_eq!(Colormap::Viridis.color(0.0), VIRIDIS[0]);
        assert_eq!(Colormap::Viridis.color(1.0), VIRIDIS[8]);
        assert_eq!(Colormap::Viridis.color(7.0), VIRIDIS[8]);
        let (lo, hi) = Colormap::Diverging.auto_range(&[-1.0, 3.0]);
        assert_eq!((lo, hi), (-3.0, 3.0));
        assert_eq!(
            Colormap::Diverging.color((0.0 - lo) / (hi - lo)),
            Rgb(247, 247, 247)
        );
    }

    /// 1,000 values in [0, 1) and two loose particles at 250: the range stays that of
    /// the body (the 99th percentile), not the outliers'.
    #[test]
    fn colour_range_ignores_a_few_outliers() {
        let mut v: Vec<f64> = (0..1000).map(|k| k as f64 / 1000.0).collect();
        v.push(250.0);
        v.push(-250.0);
        v.push(f64::NAN);
        let (lo, hi) = Colormap::Viridis.auto_range(&v);
        assert!(
            (lo - 0.01).abs() < 0.002 && (hi - 0.99).abs() < 0.002,
            "{lo} {hi}"
        );
        let (lo, hi) = Colormap::Diverging.auto_range(&v);
        assert!(lo == -hi && (hi - 0.99).abs() < 0.002, "{lo} {hi}");
    }

    #[test]
    fn ticks_are_round_and_labelled_to_their_step() {
        let t = Ticks::new(-0.03, 3.7, false);
        assert_eq!(t.step, Some(0.5));
        assert_eq!(t.bold.first(), Some(&0.0));
        assert_eq!(t.label(1.5), "1.5");
        assert_eq!(t.label(3.0), "3.0");
        let t = Ticks::new(-105.0, 105.0, false);
        assert_eq!(t.label(-100.0), "-100");
        let t = Ticks::new(0.0, 4.0e7, false);
        assert_eq!(t.label(1.0e7), "1e7");
        let t = Ticks::new(0.0, 2.5e-4, false);
        assert_eq!(t.label(5.0e-5), "5e-5");
        let t = Ticks::new(0.0075, 0.55, true);
        assert_eq!(t.bold, vec![0.01, 0.02, 0.05, 0.1, 0.2, 0.5]);
        assert!(t.light.contains(&0.5));
        let t = Ticks::new(1.0, 3000.0, true);
        assert_eq!(t.bold, vec![1.0, 10.0, 100.0, 1000.0]);
    }

    #[test]
    fn tick_text() {
        assert_eq!(fmt_tick(0.0), "0");
        assert_eq!(fmt_tick(0.0025), "0.0025");
        assert_eq!(fmt_tick(40.0), "40");
        assert_eq!(fmt_tick(1e-4), "1e-4");
        assert_eq!(fmt_tick(2.5e6), "2.5e6");
    }

    #[test]
    fn shipped_font_registers() {
        register_fonts();
        register_fonts();
    }
}
