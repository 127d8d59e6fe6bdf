//! The figures of `stride reproduce`: one small function per figure, from result data to an
//! SVG and a PNG file with the same stem.
//!
//! Everything is drawn as line series with plotters; text in the PNGs uses the DejaVu Sans
//! font embedded from `assets/` (registered once, see [`init_font`]), so no system font
//! library is needed. A [`Figure`] is a grid of [`Panel`]s, each with its own axes, labels
//! (with units), legend and series; `NaN` points split a series into separate segments.

use crate::paper::PaperError;
use plotters::coord::cartesian::Cartesian2d;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// The embedded font (DejaVu Sans, Bitstream Vera licence: `assets/DejaVuSans-LICENSE.txt`).
pub const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Registers the embedded font as `sans-serif` for the bitmap backend (idempotent).
pub fn init_font() -> Result<(), PaperError> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = ONCE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    });
    if *ok {
        Ok(())
    } else {
        Err(PaperError::Font)
    }
}

/// The PNG backend: plotters' bitmap backend with its own text rendering. plotters 0.3.7 places
/// each glyph of a bitmap text at `size / 2 + top` truncated to whole pixels, so small glyphs such
/// as "." and "," land up to half their height above the baseline ("2·233") and the letter spacing
/// jitters; here every glyph is laid out with ab_glyph on one baseline at sub-pixel positions.
pub struct Png<'a> {
    inner: BitMapBackend<'a>,
    font: ab_glyph::FontRef<'static>,
}

impl<'a> Png<'a> {
    /// Wraps a bitmap backend; fails if the embedded font cannot be read.
    pub fn new(inner: BitMapBackend<'a>) -> Result<Png<'a>, PaperError> {
        let font = ab_glyph::FontRef::try_from_slice(FONT).map_err(|_| PaperError::Font)?;
        Ok(Png { inner, font })
    }

    /// Lays out `text` at `size` px: each glyph's coverage as (x, y, coverage) relative to the
    /// text box's top left corner, and the box's width and height.
    fn layout(&self, text: &str, size: f64) -> (Vec<(i32, i32, f32)>, i32, i32) {
        use ab_glyph::{Font, ScaleFont};
        let font = self.font.as_scaled(size as f32);
        let baseline = font.ascent();
        let mut pen = 0f32;
        let mut prev: Option<ab_glyph::GlyphId> = None;
        let mut ink = Vec::new();
        for c in text.chars() {
            let id = font.glyph_id(c);
            if let Some(p) = prev {
                pen += font.kern(p, id);
            }
            let glyph = id.with_scale_and_position(size as f32, ab_glyph::point(pen, baseline));
            if let Some(outline) = self.font.outline_glyph(glyph) {
                let b = outline.px_bounds();
                outline.draw(|x, y, c| {
                    ink.push((b.min.x as i32 + x as i32, b.min.y as i32 + y as i32, c))
                });
            }
            pen += font.h_advance(id);
            prev = Some(id);
        }
        let height = (font.ascent() - font.descent()).ceil() as i32;
        (ink, pen.ceil() as i32, height)
    }
}

/// A 1 px line of a colour.
struct Thin(plotters_backend::BackendColor);

impl plotters_backend::BackendStyle for Thin {
    fn color(&self) -> plotters_backend::BackendColor {
        self.0
    }
    fn stroke_width(&self) -> u32 {
        1
    }
}

impl<'a> DrawingBackend for Png<'a> {
    type ErrorType = <BitMapBackend<'a> as DrawingBackend>::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.inner.get_size()
    }
    fn ensure_prepared(
        &mut self,
    ) -> Result<(), plotters_backend::DrawingErrorKind<Self::ErrorType>> {
        self.inner.ensure_prepared()
    }
    fn present(&mut self) -> Result<(), plotters_backend::DrawingErrorKind<Self::ErrorType>> {
        self.inner.present()
    }
    fn draw_pixel(
        &mut self,
        point: (i32, i32),
        color: plotters_backend::BackendColor,
    ) -> Result<(), plotters_backend::DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_pixel(point, color)
    }
    fn draw_line<S: plotters_backend::BackendStyle>(
        &mut self,
        from: (i32, i32),
        to: (i32, i32),
        style: &S,
    ) -> Result<(), plotters_backend::DrawingErrorKind<Self::ErrorType>> {
        // plotters-bitmap 0.3.7 fills a 1 px vertical or horizontal line from `from` to `to`
        // assuming from ≤ to; drawn the other way, an upward jump became a line to the image's
        // top edge (the stray line through the passive-divergence title): order them here
        let (from, to) = if (from.0 == to.0 && from.1 > to.1) || (from.1 == to.1 && from.0 > to.0) {
            (to, from)
        } else {
            (from, to)
        };
        self.inner.draw_line(from, to, style)
    }
    fn draw_path<S: plotters_backend::BackendStyle, I: IntoIterator<Item = (i32, i32)>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), plotters_backend::DrawingErrorKind<Self::ErrorType>> {
        // a wide line as parallel 1 px lines: plotters fills it as a polygon, whose rasterizer
        // draws near-vertical pieces of a jump as lines to the image's edge
        let w = style.stroke_width().max(1) as i32;
        let thin = Thin(style.color());
        let points: Vec<(i32, i32)> = path.into_iter().collect();
        for pair in points.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            let horizontal = (b.0 - a.0).abs() >= (b.1 - a.1).abs();
            for o in -(w - 1) / 2..=w / 2 {
                let (a, b) = if horizontal {
                    ((a.0, a.1 + o), (b.0, b.1 + o))
                } else {
                    ((a.0 + o, a.1), (b.0 + o, b.1))
                };
                self.draw_line(a, b, &thin)?;
            }
        }
        Ok(())
    }
    fn draw_rect<S: plotters_backend::BackendStyle>(
        &mut self,
        upper_left: (i32, i32),
        bottom_right: (i32, i32),
        style: &S,
        fill: bool,
    ) -> Result<(), plotters_backend::DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_rect(upper_left, bottom_right, style, fill)
    }
    fn blit_bitmap(
        &mut self,
        pos: (i32, i32),
        (iw, ih): (u32, u32),
        src: &[u8],
    ) -> Result<(), plotters_backend::DrawingErrorKind<Self::ErrorType>> {
        self.inner.blit_bitmap(pos, (iw, ih), src)
    }
    fn estimate_text_size<S: plotters_backend::BackendTextStyle>(
        &self,
        text: &str,
        style: &S,
    ) -> Result<(u32, u32), plotters_backend::DrawingErrorKind<Self::ErrorType>> {
        let (_, w, h) = self.layout(text, style.size());
        Ok((w.max(0) as u32, h.max(0) as u32))
    }
    fn draw_text<S: plotters_backend::BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: (i32, i32),
    ) -> Result<(), plotters_backend::DrawingErrorKind<Self::ErrorType>> {
        use plotters_backend::text_anchor::{HPos, VPos};
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        let (ink, width, height) = self.layout(text, style.size());
        let dx = match style.anchor().h_pos {
            HPos::Left => 0,
            HPos::Right => -width,
            HPos::Center => -width / 2,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0,
            VPos::Center => -height / 2,
            VPos::Bottom => -height,
        };
        let trans = style.transform();
        let (w, h) = self.get_size();
        for (x, y, c) in ink {
            let (x, y) = trans.transform(x + dx, y + dy);
            let (x, y) = (pos.0 + x, pos.1 + y);
            if x >= 0 && x < w as i32 && y >= 0 && y < h as i32 && c > 0.0 {
                let a = color.alpha * f64::from(c.min(1.0));
                self.inner.draw_pixel(
                    (x, y),
                    plotters_backend::BackendColor {
                        alpha: a,
                        rgb: color.rgb,
                    },
                )?;
            }
        }
        Ok(())
    }
}

/// Colours of the 1 %, 4 % and 8 % cases (and of further series in order): the Okabe–Ito
/// palette, told apart with the common forms of colour blindness (blue, vermillion, bluish
/// green, reddish purple, orange, sky blue). Cases differ by line style as well ([`DASHES`]).
pub const PALETTE: [RGBColor; 6] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
];
/// Grey, for references (the passive gait, foot edges).
pub const GREY: RGBColor = RGBColor(130, 130, 130);
/// Black, for the paper's values.
pub const PAPER: RGBColor = RGBColor(0, 0, 0);

/// How a line is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dash {
    /// A solid line.
    Solid,
    /// Long dashes.
    Dashed,
    /// Short dashes.
    Dotted,
}

/// Line styles of the cases in order, with [`PALETTE`].
pub const DASHES: [Dash; 3] = [Dash::Solid, Dash::Dashed, Dash::Dotted];

/// One curve.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text (empty: no legend entry).
    pub label: String,
    /// Points; a NaN coordinate breaks the curve.
    pub points: Vec<(f64, f64)>,
    /// Colour.
    pub color: RGBColor,
    /// Line width, px.
    pub width: u32,
    /// Line style.
    pub dash: Dash,
    /// Draw each point as a marker (a circle) instead of a line through them.
    pub markers: bool,
    /// Draw an arrowhead at the first point, pointing the way the curve sets off.
    pub arrow: bool,
}

impl Series {
    /// A curve of width 2.
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>, color: RGBColor) -> Series {
        Series {
            label: label.into(),
            points,
            color,
            width: 2,
            dash: Dash::Solid,
            markers: false,
            arrow: false,
        }
    }
    /// The `k`-th case's curve: its colour and line style.
    pub fn case(k: usize, label: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series::new(label, points, PALETTE[k % PALETTE.len()]).dash(DASHES[k % DASHES.len()])
    }
    /// The same with another line style.
    pub fn dash(mut self, d: Dash) -> Series {
        self.dash = d;
        self
    }
    /// The same with an arrowhead at its start.
    pub fn arrow(mut self) -> Series {
        self.arrow = true;
        self
    }
    /// The same drawn as markers.
    pub fn markers(mut self) -> Series {
        self.markers = true;
        self
    }
    /// The same with another line width.
    pub fn width(mut self, w: u32) -> Series {
        self.width = w;
        self
    }
}

/// Where a panel's legend goes.
#[derive(Clone, Copy, Debug)]
pub enum Legend {
    /// The corner with the fewest data points.
    Auto,
    /// Upper right.
    UpperRight,
    /// Lower right.
    LowerRight,
    /// Upper left.
    UpperLeft,
    /// Lower left.
    LowerLeft,
    /// No legend.
    None,
}

/// One set of axes.
#[derive(Clone, Debug)]
pub struct Panel {
    /// Caption above the axes.
    pub title: String,
    /// x axis label, with unit.
    pub x_label: String,
    /// y axis label, with unit.
    pub y_label: String,
    /// The curves.
    pub series: Vec<Series>,
    /// y values are log10 of the data; ticks are written as powers of ten.
    pub log_y: bool,
    /// Legend position.
    pub legend: Legend,
    /// Fixed x range (otherwise from the data).
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range (otherwise from the data).
    pub y_range: Option<(f64, f64)>,
}

impl Panel {
    /// A linear panel, legend upper right, ranges from the data.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
        series: Vec<Series>,
    ) -> Panel {
        Panel {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series,
            log_y: false,
            legend: Legend::Auto,
            x_range: None,
            y_range: None,
        }
    }
    /// With a legend position.
    pub fn legend(mut self, l: Legend) -> Panel {
        self.legend = l;
        self
    }
    /// With log10 y values (the series' y must already be positive data; they are transformed here).
    pub fn log_y(mut self) -> Panel {
        self.log_y = true;
        for s in &mut self.series {
            for p in &mut s.points {
                p.1 = if p.1 > 0.0 { p.1.log10() } else { f64::NAN };
            }
        }
        self
    }
    /// With a fixed y range.
    pub fn y_range(mut self, lo: f64, hi: f64) -> Panel {
        self.y_range = Some((lo, hi));
        self
    }
}

/// A figure: a title and a grid of panels.
#[derive(Clone, Debug)]
pub struct Figure {
    /// Title over all panels.
    pub title: String,
    /// Panels, row by row.
    pub panels: Vec<Panel>,
    /// Panels per row.
    pub cols: usize,
    /// Size of one panel, px.
    pub panel_size: (u32, u32),
}

fn range_of(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
        let d = if lo.abs() > 0.0 { 0.1 * lo.abs() } else { 1.0 };
        return (lo - d, hi + d);
    }
    (lo - 0.06 * span, hi + 0.06 * span)
}

fn segments(points: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    let mut out = vec![Vec::new()];
    for &(x, y) in points {
        if x.is_finite() && y.is_finite() {
            out.last_mut().unwrap().push((x, y));
        } else if !out.last().unwrap().is_empty() {
            out.push(Vec::new());
        }
    }
    out.retain(|s| !s.is_empty());
    for s in &mut out {
        *s = thin(s);
    }
    out
}

/// Most points a line is drawn with (the figures are 400-600 px wide per panel).
pub const MAX_POINTS: usize = 1500;

/// The indices [`thin`] keeps of `n` points: all if `n` ≤ [`MAX_POINTS`], else every k-th and
/// the last, at most [`MAX_POINTS`] (so thinning twice keeps what thinning once kept).
pub fn thin_indices(n: usize) -> Vec<usize> {
    if n <= MAX_POINTS {
        return (0..n).collect();
    }
    let k = n.div_ceil(MAX_POINTS - 1);
    let mut v: Vec<usize> = (0..n).step_by(k).collect();
    if v.last() != Some(&(n - 1)) {
        v.push(n - 1);
    }
    v
}

/// At most [`MAX_POINTS`] of `points`, evenly spread, the first and the last kept.
pub fn thin<T: Copy>(points: &[T]) -> Vec<T> {
    thin_indices(points.len())
        .into_iter()
        .map(|i| points[i])
        .collect()
}

/// Clips a polyline to the box [x0, x1] × [y0, y1] (Liang–Barsky per segment): parts outside
/// are cut and the line breaks (NaN) where it leaves, so nothing is drawn beyond a fixed range.
pub fn clip(points: &[(f64, f64)], (x0, x1): (f64, f64), (y0, y1): (f64, f64)) -> Vec<(f64, f64)> {
    let inside = |p: (f64, f64)| p.0 >= x0 && p.0 <= x1 && p.1 >= y0 && p.1 <= y1;
    let brk = (f64::NAN, f64::NAN);
    let mut out: Vec<(f64, f64)> = Vec::new();
    let mut last_in = false;
    for (k, &p) in points.iter().enumerate() {
        let finite = p.0.is_finite() && p.1.is_finite();
        let prev = if k > 0 { points[k - 1] } else { brk };
        if !finite {
            out.push(brk);
            last_in = false;
            continue;
        }
        if !(prev.0.is_finite() && prev.1.is_finite()) {
            if inside(p) {
                out.push(p);
                last_in = true;
            } else {
                last_in = false;
            }
            continue;
        }
        // the segment prev → p, clipped
        let (dx, dy) = (p.0 - prev.0, p.1 - prev.1);
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        let mut visible = true;
        for (q, r) in [
            (-dx, prev.0 - x0),
            (dx, x1 - prev.0),
            (-dy, prev.1 - y0),
            (dy, y1 - prev.1),
        ] {
            if q == 0.0 {
                if r < 0.0 {
                    visible = false;
                }
            } else {
                let t = r / q;
                if q < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
            }
        }
        if !visible || t0 > t1 {
            if last_in {
                out.push(brk);
            }
            last_in = false;
            continue;
        }
        let a = (prev.0 + t0 * dx, prev.1 + t0 * dy);
        let b = (prev.0 + t1 * dx, prev.1 + t1 * dy);
        if !last_in {
            out.push(brk);
            out.push(a);
        }
        out.push(b);
        last_in = t1 >= 1.0;
        if !last_in {
            out.push(brk);
        }
    }
    out
}

/// A 14 px arrowhead (in data coordinates, `sx`, `sy` data units per pixel) with its tip at
/// the first finite point of `points`, pointing from there to the first point 6 px away.
fn arrowhead(points: &[(f64, f64)], sx: f64, sy: f64) -> Option<Vec<(f64, f64)>> {
    let mut finite = points
        .iter()
        .take_while(|p| p.0.is_finite() && p.1.is_finite());
    let start = *finite.next()?;
    let next = finite.find(|p| ((p.0 - start.0) / sx).hypot((p.1 - start.1) / sy) >= 6.0)?;
    let (dx, dy) = ((next.0 - start.0) / sx, (next.1 - start.1) / sy);
    let n = dx.hypot(dy);
    let (ux, uy) = (dx / n, dy / n);
    let at = |along: f64, across: f64| {
        (
            start.0 + (along * ux - across * uy) * sx,
            start.1 + (along * uy + across * ux) * sy,
        )
    };
    Some(vec![at(14.0, 0.0), at(0.0, 5.0), at(0.0, -5.0)])
}

fn tick(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{v:.1e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.2}")
            .trim_end_matches('0')
            .trim_end_matches('.')
            .to_string()
    } else {
        let s = format!("{v:.4}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// The chart of one panel: `f64` data coordinates on both axes.
type PanelChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A plotters drawing error as a [`PaperError::Draw`].
fn draw_error<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> PaperError {
    PaperError::Draw {
        message: format!("{e:?}"),
    }
}

/// The panel's data window `((x0, x1), (y0, y1))`: its fixed ranges, else the data's own.
fn panel_window(p: &Panel) -> ((f64, f64), (f64, f64)) {
    let (x0, x1) = p.x_range.unwrap_or_else(|| {
        let r = range_of(p.series.iter().flat_map(|s| s.points.iter().map(|q| q.0)));
        // no padding on x for time axes: keep the data's own range
        let pad = (r.1 - r.0) * 0.06 / 1.12;
        (r.0 + pad, r.1 - pad)
    });
    let (y0, y1) = p
        .y_range
        .unwrap_or_else(|| range_of(p.series.iter().flat_map(|s| s.points.iter().map(|q| q.1))));
    ((x0, x1), (y0, y1))
}

/// Draws the panel's axes, grid, tick labels and axis labels over the window `(x0, x1)`, `(y0, y1)`.
fn draw_mesh<DB: DrawingBackend>(
    chart: &mut PanelChart<'_, DB>,
    p: &Panel,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> Result<(), PaperError> {
    let log = p.log_y;
    let (xs, ys) = ((x1 - x0).abs(), (y1 - y0).abs());
    let yfmt = move |v: &f64| {
        if log {
            format!("1e{:.0}", v)
        } else if v.abs() < 1e-9 * ys {
            "0".into()
        } else {
            tick(*v)
        }
    };
    let xfmt = move |v: &f64| {
        if v.abs() < 1e-9 * xs {
            "0".into()
        } else {
            tick(*v)
        }
    };
    chart
        .configure_mesh()
        .x_desc(&p.x_label)
        .y_desc(&p.y_label)
        .x_labels(6)
        .y_labels(if log {
            ((y1 - y0).round() as usize + 1).clamp(2, 10)
        } else {
            6
        })
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(draw_error)?;
    Ok(())
}

/// The points of series `s` as drawn: markers inside the window, each followed by a break;
/// lines clipped to the window if the panel's range is `fixed`, else as they are.
fn visible_points(
    s: &Series,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    fixed: bool,
) -> Vec<(f64, f64)> {
    if s.markers {
        s.points
            .iter()
            .copied()
            .filter(|q| {
                q.0 >= x0.min(x1) && q.0 <= x0.max(x1) && q.1 >= y0.min(y1) && q.1 <= y0.max(y1)
            })
            .flat_map(|q| [q, (f64::NAN, f64::NAN)])
            .collect()
    } else if fixed {
        clip(
            &s.points,
            (x0.min(x1), x0.max(x1)),
            (y0.min(y1), y0.max(y1)),
        )
    } else {
        s.points.clone()
    }
}

/// The three pixel spans `(from, to)` of a legend glyph's line for a series' markers and dash.
fn legend_spans(markers: bool, dash: Dash) -> ((i32, i32), (i32, i32), (i32, i32)) {
    match (markers, dash) {
        (true, _) => ((9, 13), (9, 13), (9, 13)),
        (false, Dash::Solid) => ((0, 8), (8, 15), (15, 22)),
        (false, Dash::Dashed) => ((0, 8), (13, 22), (13, 22)),
        (false, Dash::Dotted) => ((0, 3), (9, 12), (18, 21)),
    }
}

/// Draws series `s` (its `points` as drawn, its arrowhead, its legend entry on the first
/// segment) in the window `(x0, x1)`, `(y0, y1)`; true if it got a legend entry.
fn draw_panel_series<'a, DB: DrawingBackend + 'a>(
    chart: &mut PanelChart<'a, DB>,
    s: &Series,
    points: &[(f64, f64)],
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> Result<bool, PaperError> {
    let style = ShapeStyle {
        color: s.color.to_rgba(),
        filled: true,
        stroke_width: s.width,
    };
    if s.arrow {
        let (w, h) = chart.plotting_area().dim_in_pixel();
        let (sx, sy) = (
            (x1 - x0) / f64::from(w.max(1)),
            (y1 - y0) / f64::from(h.max(1)),
        );
        if let Some(head) = arrowhead(points, sx, sy) {
            chart
                .draw_series(std::iter::once(Polygon::new(head, style.filled())))
                .map_err(draw_error)?;
        }
    }
    let mut labelled = false;
    for seg in segments(points) {
        let anno = if seg.len() == 1 {
            chart
                .draw_series(seg.iter().map(|q| Circle::new(*q, 4, style.filled())))
                .map_err(draw_error)?
        } else {
            match s.dash {
                Dash::Solid => chart.draw_series(LineSeries::new(seg, style)),
                Dash::Dashed => chart.draw_series(DashedLineSeries::new(seg, 9, 5, style)),
                Dash::Dotted => chart.draw_series(DashedLineSeries::new(seg, 3, 3, style)),
            }
            .map_err(draw_error)?
        };
        if !labelled && !s.label.is_empty() {
            labelled = true;
            let (c, dash, markers) = (s.color, s.dash, s.markers);
            anno.label(s.label.clone()).legend(move |(x, y)| {
                let seg = |a: i32, b: i32| {
                    PathElement::new(vec![(x + a, y), (x + b, y)], c.stroke_width(3))
                };
                let (p, q, r) = legend_spans(markers, dash);
                EmptyElement::at((0, 0))
                    + Circle::new((x + 11, y), if markers { 4 } else { 0 }, c.filled())
                    + seg(p.0, p.1)
                    + seg(q.0, q.1)
                    + seg(r.0, r.1)
            });
        }
    }
    Ok(labelled)
}

/// The panel's legend corner: its own, or for [`Legend::Auto`] the corner of the window
/// `(x0, x1)`, `(y0, y1)` with the fewest data points.
fn legend_corner(p: &Panel, (x0, x1): (f64, f64), (y0, y1): (f64, f64)) -> Legend {
    match p.legend {
        Legend::Auto => {
            // the corner with the fewest data points
            let count = |fx: f64, fy: f64| -> usize {
                p.series
                    .iter()
                    .flat_map(|s| s.points.iter())
                    .filter(|q| {
                        let (u, v) = ((q.0 - x0) / (x1 - x0), (q.1 - y0) / (y1 - y0));
                        (if fx > 0.5 { u > 0.55 } else { u < 0.45 })
                            && (if fy > 0.5 { v > 0.6 } else { v < 0.4 })
                    })
                    .count()
            };
            let c = [
                (Legend::UpperRight, count(1.0, 1.0)),
                (Legend::LowerRight, count(1.0, 0.0)),
                (Legend::UpperLeft, count(0.0, 1.0)),
                (Legend::LowerLeft, count(0.0, 0.0)),
            ];
            c.iter().min_by_key(|x| x.1).unwrap().0
        }
        other => other,
    }
}

/// plotters' position for a legend corner; `None` for [`Legend::None`].
fn label_position(legend: Legend) -> Option<SeriesLabelPosition> {
    Some(match legend {
        Legend::Auto => SeriesLabelPosition::UpperRight,
        Legend::UpperRight => SeriesLabelPosition::UpperRight,
        Legend::LowerRight => SeriesLabelPosition::LowerRight,
        Legend::UpperLeft => SeriesLabelPosition::UpperLeft,
        Legend::LowerLeft => SeriesLabelPosition::LowerLeft,
        Legend::None => return None,
    })
}

/// Draws one panel into `area`: the axes, every series and the legend.
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
) -> Result<(), PaperError> {
    let ((x0, x1), (y0, y1)) = panel_window(p);
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", 17))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(72)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(draw_error)?;
    draw_mesh(&mut chart, p, (x0, x1), (y0, y1))?;
    let mut any_label = false;
    let fixed = p.x_range.is_some() || p.y_range.is_some();
    for s in &p.series {
        let points = visible_points(s, (x0, x1), (y0, y1), fixed);
        any_label |= draw_panel_series(&mut chart, s, &points, (x0, x1), (y0, y1))?;
    }
    let Some(pos) = label_position(legend_corner(p, (x0, x1), (y0, y1))) else {
        return Ok(());
    };
    if any_label {
        chart
            .configure_series_labels()
            .position(pos)
            .label_font(("sans-serif", 13))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .draw()
            .map_err(draw_error)?;
    }
    Ok(())
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, fig: &Figure) -> Result<(), PaperError> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| PaperError::Draw {
        message: format!("{e:?}"),
    };
    root.fill(&WHITE).map_err(err)?;
    let (top, rest) = root.split_vertically(40);
    top.draw(&Text::new(
        fig.title.clone(),
        (14, 10),
        ("sans-serif", 21).into_font().color(&BLACK),
    ))
    .map_err(err)?;
    let rows = fig.panels.len().div_ceil(fig.cols);
    let areas = rest.split_evenly((rows, fig.cols));
    for (a, p) in areas.iter().zip(&fig.panels) {
        draw_panel(a, p)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

/// Writes `stem.svg` and `stem.png` under `dir`; returns both paths.
pub fn save(dir: &Path, stem: &str, fig: &Figure) -> Result<Vec<PathBuf>, PaperError> {
    init_font()?;
    let rows = fig.panels.len().div_ceil(fig.cols) as u32;
    let size = (
        fig.panel_size.0 * fig.cols as u32,
        fig.panel_size.1 * rows + 40,
    );
    let svg = dir.join(format!("{stem}.svg"));
    let png = dir.join(format!("{stem}.png"));
    let plot = |figure: &Path| {
        let figure = figure.to_path_buf();
        move |e: PaperError| PaperError::Plot {
            figure,
            source: Box::new(e),
        }
    };
    draw(SVGBackend::new(&svg, size).into_drawing_area(), fig).map_err(plot(&svg))?;
    let mut pixels = vec![0u8; size.0 as usize * size.1 as usize * 3];
    draw(
        Png::new(BitMapBackend::with_buffer(&mut pixels, size))?.into_drawing_area(),
        fig,
    )
    .map_err(plot(&png))?;
    write_png(&png, size, &pixels).map_err(plot(&png))?;
    Ok(vec![svg, png])
}

/// Encodes an RGB buffer as a PNG file (the `png` crate: the bitmap backend's own encoder
/// would compile the whole `image` crate for this one call).
fn write_png(path: &Path, size: (u32, u32), rgb: &[u8]) -> Result<(), PaperError> {
    let png_err = |e: png::EncodingError| PaperError::Png {
        message: e.to_string(),
    };
    let file = std::fs::File::create(path).map_err(|e| PaperError::Png {
        message: e.to_string(),
    })?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), size.0, size.1);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(png_err)?;
    writer.write_image_data(rgb).map_err(png_err)?;
    writer.finish().map_err(png_err)
}

/// A one-gain-at-a-time curve: gain name, (value, foot length in m) points, and the foot
/// length at the centre.
#[derive(Clone, Debug)]
pub struct GainCurve {
    /// `k11` … `k2n`.
    pub name: String,
    /// (gain value, required foot length in m).
    pub points: Vec<(f64, f64)>,
}

/// Fig. 2: required foot length against each gain around the optimum, for the exact model and
/// under the model error, as the change from the value at the optimum (mm), one panel per gain,
/// with the paper's optimal gain (`paper_gains`, eq. 26) marked where given.
pub fn fig02_gain_curves(
    dir: &Path,
    exact: &[GainCurve],
    error: &[GainCurve],
    center: &[f64],
    paper_gains: &[f64],
    error_label: &str,
) -> Result<Vec<PathBuf>, PaperError> {
    let rel = |c: &GainCurve, j: usize| -> Vec<(f64, f64)> {
        let at = c
            .points
            .iter()
            .min_by(|a, b| (a.0 - center[j]).abs().total_cmp(&(b.0 - center[j]).abs()))
            .map_or(0.0, |p| p.1);
        c.points
            .iter()
            .map(|&(x, y)| {
                (
                    x,
                    if y.is_finite() {
                        (y - at) * 1000.0
                    } else {
                        f64::NAN
                    },
                )
            })
            .collect()
    };
    let mut panels = Vec::new();
    for j in 0..center.len() {
        let mut series = Vec::new();
        if let Some(c) = exact.get(j) {
            series.push(Series::new("exact model", rel(c, j), PALETTE[0]).width(3));
        }
        if let Some(c) = error.get(j) {
            series.push(Series::case(1, error_label, rel(c, j)));
        }
        if let Some(k) = paper_gains.get(j) {
            let ys: Vec<f64> = series
                .iter()
                .flat_map(|s: &Series| s.points.iter().map(|p| p.1))
                .filter(|y| y.is_finite())
                .collect();
            let (lo, hi) = range_of(ys.into_iter());
            series.push(
                Series::new(
                    format!("paper's gain {k:.0}"),
                    vec![(*k, lo), (*k, hi)],
                    PAPER,
                )
                .width(1)
                .dash(Dash::Dashed),
            );
        }
        let name = error
            .get(j)
            .or(exact.get(j))
            .map_or(String::new(), |c| c.name.clone());
        panels.push(Panel::new(
            format!("{name} (others at the optimum)"),
            format!("{name} (gain value, SI units)"),
            "ΔL_foot from optimum (mm)",
            series,
        ));
    }
    save(
        dir,
        "fig02_gain_curves",
        &Figure {
            title:
                "Fig. 2: required foot length against each gain around the optimum (4 % deviation)"
                    .into(),
            panels,
            cols: 3,
            panel_size: (440, 330),
        },
    )
}

/// One controlled case for Figs. 3–14: label and, per sample, the values of each quantity.
#[derive(Clone, Debug)]
pub struct CaseSeries {
    /// e.g. "1 %".
    pub label: String,
    /// Time from the stance start, s.
    pub t: Vec<f64>,
    /// q̃ per sample, one entry per stance coordinate.
    pub q_err: Vec<Vec<f64>>,
    /// q̃̇ per sample.
    pub qd_err: Vec<Vec<f64>>,
    /// u per sample, one entry per stance input.
    pub u: Vec<Vec<f64>>,
    /// (time, ZMP relative to the ankle in m); NaN breaks the line where samples are excluded.
    pub zmp: Vec<(f64, f64)>,
    /// Normal force, N.
    pub normal: Vec<f64>,
}

/// One panel per component `k` of `pick`'s rows, every case in each panel.
fn case_panels(
    cases: &[CaseSeries],
    pick: impl Fn(&CaseSeries) -> &Vec<Vec<f64>>,
    titles: &[String],
    ylabels: &[String],
) -> Vec<Panel> {
    (0..titles.len())
        .map(|k| {
            let series = cases
                .iter()
                .enumerate()
                .map(|(c, cs)| {
                    Series::case(
                        c,
                        cs.label.clone(),
                        cs.t.iter()
                            .zip(pick(cs))
                            .map(|(t, row)| (*t, row.get(k).copied().unwrap_or(f64::NAN)))
                            .collect(),
                    )
                })
                .collect();
            Panel::new(
                titles[k].clone(),
                "time from touchdown (s)",
                ylabels[k].clone(),
                series,
            )
        })
        .collect()
}

fn case_figure(
    dir: &Path,
    stem: &str,
    title: String,
    panels: Vec<Panel>,
) -> Result<Vec<PathBuf>, PaperError> {
    save(
        dir,
        stem,
        &Figure {
            title,
            panels,
            cols: 3,
            panel_size: (460, 340),
        },
    )
}

/// Figs. 3/7/11: position errors q̃ in the first stance (one panel per stance coordinate
/// `coords`), the cases in each panel.
pub fn fig03_position_error(
    dir: &Path,
    cases: &[CaseSeries],
    coords: &[&str],
) -> Result<Vec<PathBuf>, PaperError> {
    position_error_figure(
        dir,
        "fig03_07_11_position_error",
        "Figs. 3, 7, 11: position error in the first stance, finite-time controller, 1 / 4 / 8 % deviation",
        cases,
        coords,
    )
}

/// The position errors of [`fig03_position_error`] as the figure `stem` with `title`.
pub fn position_error_figure(
    dir: &Path,
    stem: &str,
    title: &str,
    cases: &[CaseSeries],
    coords: &[&str],
) -> Result<Vec<PathBuf>, PaperError> {
    let titles: Vec<String> = coords.iter().map(|c| format!("{c} error")).collect();
    let ylabels: Vec<String> = coords.iter().map(|c| format!("{c} - {c}_d")).collect();
    let panels = case_panels(cases, |c| &c.q_err, &titles, &ylabels);
    case_figure(dir, stem, title.into(), panels)
}

/// Figs. 4/8/12: velocity errors.
pub fn fig04_velocity_error(
    dir: &Path,
    cases: &[CaseSeries],
    coords: &[&str],
) -> Result<Vec<PathBuf>, PaperError> {
    let titles: Vec<String> = coords
        .iter()
        .map(|c| format!("{c} velocity error"))
        .collect();
    let ylabels: Vec<String> = coords.iter().map(|c| format!("{c}' - {c}_d'")).collect();
    let panels = case_panels(cases, |c| &c.qd_err, &titles, &ylabels);
    case_figure(dir, "fig04_08_12_velocity_error", "Figs. 4, 8, 12: velocity error in the first stance, finite-time controller, 1 / 4 / 8 % deviation".into(), panels)
}

/// The two edges `±half` of a foot from time 0 to `t_end`, as one broken series' points.
fn foot_edges(half: f64, t_end: f64) -> Vec<(f64, f64)> {
    vec![
        (0.0, half),
        (t_end, half),
        (f64::NAN, f64::NAN),
        (0.0, -half),
        (t_end, -half),
    ]
}

/// The model's foot edges (grey, `±foot / 2`) up to `t_end`.
fn model_foot_edges(foot: f64, t_end: f64) -> Series {
    Series::new(
        format!("model's foot edges ±{:.3} m", foot / 2.0),
        foot_edges(foot / 2.0, t_end),
        GREY,
    )
    .width(1)
}

/// The ZMP panel of case `c`: its ZMP, the model's foot edges and the paper's foot `paper`, if given.
fn zmp_case_panel(c: usize, cs: &CaseSeries, foot: f64, paper: Option<f64>, t_end: f64) -> Panel {
    let (lo, hi) = cs
        .zmp
        .iter()
        .map(|p| p.1)
        .filter(|z| z.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |a, z| {
            (a.0.min(z), a.1.max(z))
        });
    let mut series = vec![
        Series::case(
            c,
            format!("ZMP, {} (range {:.3} m)", cs.label, hi - lo),
            cs.zmp.clone(),
        ),
        model_foot_edges(foot, t_end),
    ];
    series.extend(paper.map(|l| {
        Series::new(
            format!("paper's foot, {l:.3} m"),
            foot_edges(l / 2.0, t_end),
            PAPER,
        )
        .width(1)
        .dash(Dash::Dashed)
    }));
    Panel::new(
        format!("ZMP, {} deviation", cs.label),
        "time from touchdown (s)",
        "x_zmp - x_ankle (m)",
        series,
    )
}

/// The ZMP of every case clipped to `±foot`, with the model's foot edges, up to `t_end`.
fn zmp_near_foot_panel(cases: &[CaseSeries], foot: f64, t_end: f64) -> Panel {
    let mut near: Vec<Series> = cases
        .iter()
        .enumerate()
        .map(|(c, cs)| Series::case(c, format!("ZMP, {}", cs.label), cs.zmp.clone()))
        .collect();
    near.push(model_foot_edges(foot, t_end));
    let mut near = Panel::new(
        format!("near the foot: every case, clipped to ±{:.2} m", foot),
        "time from touchdown (s)",
        "x_zmp - x_ankle (m)",
        near,
    )
    .y_range(-foot, foot);
    near.x_range = Some((0.0, t_end));
    near
}

/// The normal ground force of every case.
fn normal_force_panel(cases: &[CaseSeries]) -> Panel {
    let series = cases
        .iter()
        .enumerate()
        .map(|(c, cs)| {
            Series::case(
                c,
                cs.label.clone(),
                cs.t.iter().zip(&cs.normal).map(|(t, n)| (*t, *n)).collect(),
            )
        })
        .collect();
    Panel::new(
        "normal ground force (ZMP needs N >= 5 % of weight)",
        "time from touchdown (s)",
        "N (N)",
        series,
    )
}

/// Figs. 5/9/13: the ZMP relative to the ankle, one panel per case (their scales differ
/// by orders of magnitude), with the model's foot edges (grey) and the foot the paper reports
/// for that case (black dashes, `paper_foot[k]`, if given); a panel of every case clipped to
/// twice the foot, where the edges show at any deviation; and the normal force.
pub fn fig05_zmp(
    dir: &Path,
    cases: &[CaseSeries],
    foot: f64,
    paper_foot: &[f64],
) -> Result<Vec<PathBuf>, PaperError> {
    zmp_figure(
        dir,
        "fig05_09_13_zmp",
        "Figs. 5, 9, 13: ZMP during the first stance (relative to the ankle), 1 / 4 / 8 % deviation",
        cases,
        foot,
        paper_foot,
    )
}

/// The ZMP panels of [`fig05_zmp`] as the figure `stem` with `title`.
pub fn zmp_figure(
    dir: &Path,
    stem: &str,
    title: &str,
    cases: &[CaseSeries],
    foot: f64,
    paper_foot: &[f64],
) -> Result<Vec<PathBuf>, PaperError> {
    let t_end = cases
        .iter()
        .filter_map(|c| c.t.last().copied())
        .fold(0.0, f64::max)
        .max(1e-3);
    let mut panels: Vec<Panel> = cases
        .iter()
        .enumerate()
        .map(|(c, cs)| zmp_case_panel(c, cs, foot, paper_foot.get(c).copied(), t_end))
        .collect();
    panels.push(zmp_near_foot_panel(cases, foot, t_end));
    panels.push(normal_force_panel(cases));
    save(
        dir,
        stem,
        &Figure {
            title: title.into(),
            panels,
            cols: 3,
            panel_size: (500, 340),
        },
    )
}

/// Figs. 6/10/14: the stance inputs (one panel per input `inputs`).
pub fn fig06_inputs(
    dir: &Path,
    cases: &[CaseSeries],
    inputs: &[&str],
) -> Result<Vec<PathBuf>, PaperError> {
    inputs_figure(
        dir,
        "fig06_10_14_inputs",
        "Figs. 6, 10, 14: control inputs in the first stance, finite-time controller, 1 / 4 / 8 % deviation",
        cases,
        inputs,
    )
}

/// The inputs of [`fig06_inputs`] as the figure `stem` with `title`.
pub fn inputs_figure(
    dir: &Path,
    stem: &str,
    title: &str,
    cases: &[CaseSeries],
    inputs: &[&str],
) -> Result<Vec<PathBuf>, PaperError> {
    let titles: Vec<String> = inputs.iter().map(|u| format!("input {u}")).collect();
    let ylabels: Vec<String> = inputs.iter().map(|u| format!("{u} (N m or N)")).collect();
    let panels = case_panels(cases, |c| &c.u, &titles, &ylabels);
    case_figure(dir, stem, title.into(), panels)
}

/// Phase-diagram curves of one controller: label and (q1, q̇1) pieces.
#[derive(Clone, Debug)]
pub struct PhaseCurve {
    /// e.g. "1 % (failed at step 2)".
    pub label: String,
    /// (q1, q̇1) with NaN between pieces.
    pub points: Vec<(f64, f64)>,
}

/// Fig. 15: q1 against q̇1 for the LQR (point feet) beside the finite-time controller, each run's
/// start marked. Both panels show the same view, around the passive gait and the finite-time
/// runs; LQR runs that leave it are clipped at its edge (the title says so).
pub fn fig15_phase(
    dir: &Path,
    lqr: &[PhaseCurve],
    ftc: &[PhaseCurve],
    passive: &[(f64, f64)],
) -> Result<Vec<PathBuf>, PaperError> {
    let in_view: Vec<(f64, f64)> = passive
        .iter()
        .chain(ftc.iter().flat_map(|c| c.points.iter()))
        .copied()
        .collect();
    let pad = |r: (f64, f64)| {
        let d = 0.25 * (r.1 - r.0);
        (r.0 - d, r.1 + d)
    };
    let xr = pad(range_of(in_view.iter().map(|p| p.0)));
    let yr = pad(range_of(in_view.iter().map(|p| p.1)));
    let leaves = |c: &PhaseCurve| {
        c.points.iter().any(|p| {
            p.0.is_finite()
                && p.1.is_finite()
                && (p.0 < xr.0 || p.0 > xr.1 || p.1 < yr.0 || p.1 > yr.1)
        })
    };
    let mk = |title: String, curves: &[PhaseCurve]| {
        let mut s = vec![Series::new("passive gait", passive.to_vec(), GREY).width(4)];
        for (c, p) in curves.iter().enumerate() {
            let label = if leaves(p) {
                format!("{} (leaves the view)", p.label)
            } else {
                p.label.clone()
            };
            s.push(Series::case(c, label, p.points.clone()).width(1).arrow());
        }
        for (c, p) in curves.iter().enumerate() {
            if let Some(start) = p.points.iter().find(|q| q.0.is_finite() && q.1.is_finite()) {
                let label = if c == 0 {
                    "start of each run (arrow: its way)"
                } else {
                    ""
                };
                s.push(Series::new(label, vec![*start], PALETTE[c % PALETTE.len()]).markers());
            }
        }
        let mut panel = Panel::new(title, "q1 (rad)", "q1' (rad/s)", s).y_range(yr.0, yr.1);
        panel.x_range = Some(xr);
        panel
    };
    let clipped = lqr.iter().any(leaves);
    let panels = vec![
        mk(
            format!(
                "event-based LQR (point feet, contact not enforced){}",
                if clipped { ", clipped" } else { "" }
            ),
            lqr,
        ),
        mk("finite-time controller".into(), ftc),
    ];
    save(
        dir,
        "fig15_phase_diagram",
        &Figure {
            title: "Fig. 15: phase diagram of the stance leg, 10 steps from 1 / 4 / 8 % deviation"
                .into(),
            panels,
            cols: 2,
            panel_size: (600, 440),
        },
    )
}

/// One gait of the family: speed, stance and flight durations, largest |multiplier|.
#[derive(Clone, Copy, Debug)]
pub struct FamilyPoint {
    /// m/s.
    pub speed: f64,
    /// s.
    pub stance: f64,
    /// s.
    pub flight: f64,
    /// Largest modulus of the multipliers.
    pub max_multiplier: f64,
    /// Smallest shank length over the stance, m.
    pub min_leg: f64,
}

/// The gait family: durations and instability against speed.
pub fn fig_gait_family(
    dir: &Path,
    fam: &[FamilyPoint],
    default_speed: f64,
) -> Result<Vec<PathBuf>, PaperError> {
    let p = |f: fn(&FamilyPoint) -> f64| fam.iter().map(|g| (g.speed, f(g))).collect::<Vec<_>>();
    let tmax = fam
        .iter()
        .map(|g| g.stance.max(g.flight))
        .fold(0.0, f64::max);
    let m_hi = fam.iter().map(|g| g.max_multiplier).fold(1.0, f64::max);
    let panels = vec![
        Panel::new(
            "stance and flight duration",
            "forward speed (m/s)",
            "duration (s)",
            vec![
                Series::new("stance", p(|g| g.stance), PALETTE[0]),
                Series::case(1, "flight", p(|g| g.flight)),
                Series::new(
                    format!("default gait {default_speed:.2} m/s"),
                    vec![(default_speed, 0.0), (default_speed, tmax)],
                    GREY,
                )
                .width(1),
            ],
        ),
        Panel::new(
            "smallest stance shank length",
            "forward speed (m/s)",
            "min b over the stance (m)",
            vec![
                Series::new("min b", p(|g| g.min_leg), PALETTE[3]),
                Series::new(
                    format!("default gait {default_speed:.2} m/s"),
                    vec![(default_speed, 0.0), (default_speed, 0.5)],
                    GREY,
                )
                .width(1),
            ],
        ),
        Panel::new(
            "instability: largest |multiplier|",
            "forward speed (m/s)",
            "max |multiplier| (dimensionless)",
            vec![
                Series::new("max |multiplier|", p(|g| g.max_multiplier), PALETTE[2]),
                Series::new(
                    format!("default gait {default_speed:.2} m/s"),
                    vec![(default_speed, 1.0), (default_speed, m_hi)],
                    GREY,
                )
                .width(1),
            ],
        )
        .log_y(),
    ];
    save(
        dir,
        "fig_gait_family",
        &Figure {
            title: "The passive gait family of the default robot (the paper's 10 m/s is not in it)"
                .into(),
            panels,
            cols: 3,
            panel_size: (460, 380),
        },
    )
}

/// The passive run from a small deviation: touchdown error per step (log) and q1 against time.
pub fn fig_passive_divergence(
    dir: &Path,
    errors: &[(f64, f64)],
    q1_dev: &[(f64, f64)],
    q1_gait: &[(f64, f64)],
    label: &str,
    failure: &str,
) -> Result<Vec<PathBuf>, PaperError> {
    let panels = vec![
        Panel::new(
            format!("touchdown error, passive, {label} deviation"),
            "step",
            "||x_k - x*||",
            vec![Series::new(
                format!("passive {failure}"),
                errors.to_vec(),
                PALETTE[1],
            )],
        )
        .log_y(),
        Panel::new(
            "stance-leg angle q1",
            "time (s)",
            "q1 (rad)",
            vec![
                Series::new("periodic gait", q1_gait.to_vec(), GREY).width(3),
                Series::case(1, format!("{label} deviation"), q1_dev.to_vec()).width(1),
            ],
        ),
    ];
    save(
        dir,
        "fig_passive_divergence",
        &Figure {
            title: "Without control the gait is unstable: a small deviation grows step by step"
                .into(),
            panels,
            cols: 2,
            panel_size: (560, 380),
        },
    )
}

/// Touchdown error per step for both controllers, log scale.
pub fn fig_touchdown_errors(
    dir: &Path,
    ftc: &[(String, Vec<(f64, f64)>)],
    lqr: &[(String, Vec<(f64, f64)>)],
) -> Result<Vec<PathBuf>, PaperError> {
    let mk = |title: &str, v: &[(String, Vec<(f64, f64)>)]| {
        Panel::new(
            title,
            "step (0 = start)",
            "||x_k - x*|| (section state)",
            v.iter()
                .enumerate()
                .map(|(c, (l, p))| Series::case(c, l.clone(), p.clone()))
                .collect(),
        )
        .log_y()
    };
    let mut panels = vec![
        mk("finite-time controller", ftc),
        mk("event-based LQR (point feet, contact not enforced)", lqr),
    ];
    let all: Vec<f64> = panels
        .iter()
        .flat_map(|p| p.series.iter().flat_map(|s| s.points.iter().map(|q| q.1)))
        .filter(|v| v.is_finite())
        .collect();
    let lo = all.iter().cloned().fold(f64::INFINITY, f64::min).floor();
    let hi = all.iter().cloned().fold(f64::NEG_INFINITY, f64::max).ceil() + 1.0;
    if lo.is_finite() && hi.is_finite() {
        for p in &mut panels {
            p.y_range = Some((lo, hi));
        }
    }
    save(
        dir,
        "fig_touchdown_errors",
        &Figure {
            title: "Error at each touchdown over 10 steps, both controllers, 1 / 4 / 8 % deviation"
                .into(),
            panels,
            cols: 2,
            panel_size: (560, 400),
        },
    )
}

/// The required foot length against the deviation beside the paper's: the threshold sweep for
/// a `foot` m foot (`sweep`: deviation as a fraction, foot length in m), stride's first stances
/// (`cases`), the paper's (`paper_cases`), the foot, and both thresholds; log scale.
pub fn fig_threshold(
    dir: &Path,
    sweep: &[(f64, f64)],
    cases: &[(f64, f64)],
    paper_cases: &[(f64, f64)],
    foot: f64,
    threshold: f64,
    paper_threshold: f64,
) -> Result<Vec<PathBuf>, PaperError> {
    let pct = |v: &[(f64, f64)]| v.iter().map(|p| (100.0 * p.0, p.1)).collect::<Vec<_>>();
    let x_hi = sweep
        .iter()
        .chain(cases)
        .chain(paper_cases)
        .map(|p| 100.0 * p.0)
        .fold(100.0 * paper_threshold, f64::max);
    let ys: Vec<f64> = sweep
        .iter()
        .chain(cases)
        .chain(paper_cases)
        .map(|p| p.1)
        .filter(|y| *y > 0.0 && y.is_finite())
        .collect();
    let lo = ys.iter().cloned().fold(foot, f64::min);
    let hi = ys.iter().cloned().fold(foot, f64::max);
    let vertical = |x: f64| vec![(100.0 * x, lo), (100.0 * x, hi)];
    let series = vec![
        Series::case(
            0,
            format!("stride: sweep, {foot:.2} m foot, 2 steps"),
            pct(sweep),
        ),
        Series::case(1, "stride: first stance, 10-step cases", pct(cases)).markers(),
        Series::new("paper: required foot length", pct(paper_cases), PAPER).markers(),
        Series::new(
            format!("foot {foot:.2} m"),
            vec![(0.0, foot), (x_hi, foot)],
            GREY,
        )
        .width(1),
        Series::case(
            0,
            format!("stride's threshold {:.3} %", 100.0 * threshold),
            vertical(threshold),
        )
        .width(1)
        .dash(Dash::Dotted),
        Series::new(
            format!("paper's threshold {:.2} %", 100.0 * paper_threshold),
            vertical(paper_threshold),
            PAPER,
        )
        .width(1)
        .dash(Dash::Dashed),
    ];
    let panel = Panel::new(
        "required foot length against the deviation",
        "deviation (% of ||x*||)",
        "required foot length (m)",
        series,
    )
    .log_y();
    save(
        dir,
        "fig_threshold",
        &Figure {
            title: "Deviation threshold for a 30 cm foot: stride beside the paper".into(),
            panels: vec![panel],
            cols: 1,
            panel_size: (760, 440),
        },
    )
}

/// The points an animation draws (indices in the rows' points): the hip (the fall point), the
/// two feet (the first stance foot and the one it swaps with), the centre of mass.
#[derive(Clone, Copy, Debug)]
pub struct AnimationPoints {
    /// The fall point.
    pub hip: usize,
    /// The feet.
    pub feet: [usize; 2],
    /// The centre of mass.
    pub com: usize,
}

/// A self-contained HTML page animating a recorded run: a stick figure with both legs (hip to
/// ankle), the hip, flat feet of length `foot`, the ground, and the ZMP
/// (`zmp_world_x`, one per row, NaN where there is none) as a red marker; play/pause, a time
/// slider and a playback-speed choice. The frames are the rows resampled at 200 Hz.
pub fn animation_html(
    title: &str,
    rows: &[crate::sim::trajectory::Row],
    zmp_world_x: &[f64],
    points: AnimationPoints,
    foot: f64,
) -> String {
    use std::fmt::Write as _;
    let dt = 1.0 / 200.0;
    let (t0, t1) = (
        rows.first().map_or(0.0, |r| r.t),
        rows.last().map_or(0.0, |r| r.t),
    );
    let mut frames = String::from("[");
    let mut i = 0usize;
    let mut t = t0;
    let r6 = |v: f64| (v * 1e4).round() / 1e4;
    while t <= t1 + 1e-12 && !rows.is_empty() {
        while i + 1 < rows.len() && rows[i + 1].t < t {
            i += 1;
        }
        let j = (i + 1).min(rows.len() - 1);
        let (a, b) = (&rows[i], &rows[j]);
        let w = if b.t > a.t {
            ((t - a.t) / (b.t - a.t)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let lerp = |k: usize| a.points[k] * (1.0 - w) + b.points[k] * w;
        let (hip, f1, f2, com) = (
            lerp(points.hip),
            lerp(points.feet[0]),
            lerp(points.feet[1]),
            lerp(points.com),
        );
        let near = if w < 0.5 { i } else { j };
        let z = zmp_world_x.get(near).copied().unwrap_or(f64::NAN);
        let stance = if rows[near].phase == crate::sim::hybrid::PhaseKind::Stance {
            if f1.y.abs() <= f2.y.abs() {
                1
            } else {
                2
            }
        } else {
            0
        };
        let zs = if z.is_finite() {
            format!("{}", r6(z))
        } else {
            "null".into()
        };
        let _ = write!(
            frames,
            "[{},{},{},{},{},{},{},{},{},{},{}],",
            r6(t - t0),
            r6(hip.x),
            r6(hip.y),
            r6(f1.x),
            r6(f1.y),
            r6(f2.x),
            r6(f2.y),
            r6(com.x),
            r6(com.y),
            zs,
            stance
        );
        t += dt;
    }
    if frames.ends_with(',') {
        frames.pop();
    }
    frames.push(']');
    let title_html = title.replace('&', "&amp;").replace('<', "&lt;");
    ANIMATION_TEMPLATE
        .replace("__TITLE__", &title_html)
        .replace("__FRAMES__", &frames)
        .replace("__FOOT__", &foot.to_string())
        .replace("__DT__", &dt.to_string())
}

const ANIMATION_TEMPLATE: &str = r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>__TITLE__</title>
<style>body{font-family:sans-serif;margin:16px;background:#fafafa}canvas{background:#fff;border:1px solid #ccc;display:block}
#ctl{margin:8px 0;display:flex;gap:12px;align-items:center}#t{width:520px}</style></head>
<body><h3>__TITLE__</h3>
<canvas id="c" width="960" height="480"></canvas>
<div id="ctl"><button id="play">Pause</button><input id="t" type="range" min="0" max="0" value="0" step="1">
<span id="time"></span><label>speed <select id="speed"><option value="1">1x</option><option value="0.5">0.5x</option><option value="0.25" selected>0.25x</option><option value="0.1">0.1x</option></select></label></div>
<p style="font-size:13px;color:#555">Blue: leg 1, orange: leg 2 (hip to ankle), black: the hip, green cross: centre of mass,
red triangle: the ZMP on the ground (an arrow at the edge when it lies outside the view). The stance foot is drawn on the ground; feet are __FOOT__ m long. As in the paper, the swing leg's massless shank is shortened to clear the ground where the model's fixed-length swing leg would reach below it.</p>
<script>
const F=__FRAMES__, FOOT=__FOOT__, DT=__DT__;
const c=document.getElementById('c'), g=c.getContext('2d'), sl=document.getElementById('t'), pb=document.getElementById('play'), tt=document.getElementById('time'), sp=document.getElementById('speed');
sl.max=F.length-1; let k=0, playing=true, last=null, acc=0;
const S=220; // px per m
function X(x,cx){return c.width/2+(x-cx)*S} function Y(y){return c.height-60-y*S}
function leg(hx,hy,fx,fy,col,stance){if(!stance&&fy<0.02){const s=(hy-0.02)/(hy-fy);fx=hx+s*(fx-hx);fy=0.02;}const dx=fx-hx,dy=fy-hy,L=Math.hypot(dx,dy),ux=dx/L,uy=dy/L;
 g.strokeStyle=col;g.lineWidth=5;g.beginPath();g.moveTo(X(hx,cx),Y(hy));g.lineTo(X(fx,cx),Y(fy));g.stroke();
 g.lineWidth=stance?5:3;g.beginPath();g.moveTo(X(fx-FOOT/2,cx),Y(fy));g.lineTo(X(fx+FOOT/2,cx),Y(fy));g.stroke();}
let cx=0;
function draw(){const f=F[k];cx=f[1];g.clearRect(0,0,c.width,c.height);
 g.strokeStyle='#444';g.lineWidth=2;g.beginPath();g.moveTo(0,Y(0));g.lineTo(c.width,Y(0));g.stroke();
 g.strokeStyle='#bbb';g.lineWidth=1;const x0=Math.floor(cx-3);for(let m=x0;m<cx+3;m+=0.5){g.beginPath();g.moveTo(X(m,cx),Y(0));g.lineTo(X(m,cx),Y(0)+8);g.stroke();}
 leg(f[1],f[2],f[5],f[6],'#ff7f0e',f[10]==2); leg(f[1],f[2],f[3],f[4],'#1f77b4',f[10]==1);
 g.fillStyle='#000';g.beginPath();g.arc(X(f[1],cx),Y(f[2]),13,0,7);g.fill();
 g.strokeStyle='#2ca02c';g.lineWidth=2;const px=X(f[7],cx),py=Y(f[8]);g.beginPath();g.moveTo(px-7,py);g.lineTo(px+7,py);g.moveTo(px,py-7);g.lineTo(px,py+7);g.stroke();
 if(f[9]!==null){let zx=X(f[9],cx);g.fillStyle='#d62728';const out=zx<10||zx>c.width-10;zx=Math.min(Math.max(zx,10),c.width-10);
  g.beginPath();g.moveTo(zx,Y(0)+2);g.lineTo(zx-8,Y(0)+16);g.lineTo(zx+8,Y(0)+16);g.fill();
  g.font='13px sans-serif';g.fillText('ZMP '+(f[9]-(f[10]==1?f[3]:f[5])).toFixed(3)+' m from the ankle'+(out?' (off view)':''),Math.min(zx,c.width-260),Y(0)+34);}
 g.fillStyle='#000';g.font='14px sans-serif';g.fillText(f[10]?('stance, leg '+f[10]):'flight',12,22);
 tt.textContent='t = '+f[0].toFixed(3)+' s';sl.value=k;}
function tick(ts){if(last===null)last=ts;const d=(ts-last)/1000;last=ts;
 if(playing){acc+=d*parseFloat(sp.value);while(acc>=DT){acc-=DT;k=(k+1)%F.length;}draw();}requestAnimationFrame(tick);}
pb.onclick=()=>{playing=!playing;pb.textContent=playing?'Pause':'Play';};
sl.oninput=()=>{k=parseInt(sl.value);playing=false;pb.textContent='Play';draw();};
draw();requestAnimationFrame(tick);
</script></body></html>
"#;

/// The map of `stride design`: the speeds of the passive family found against the free
/// parameter (log10 of it when `log_x`), one pair of curves (slowest, fastest) per value of a
/// second free parameter (`groups`: its label and the (value, slowest, fastest) points; NaN
/// where no family was found), and the target speed.
pub fn fig_design_map(
    dir: &Path,
    x_label: &str,
    log_x: bool,
    target: f64,
    groups: &[(String, Vec<(f64, f64, f64)>)],
) -> Result<Vec<PathBuf>, PaperError> {
    let x = |v: f64| if log_x { v.log10() } else { v };
    let mut series = Vec::new();
    let mut xs = Vec::new();
    for (k, (label, pts)) in groups.iter().enumerate() {
        let sep = if label.is_empty() { "" } else { ", " };
        series.push(
            Series::case(
                k,
                format!("fastest{sep}{label}"),
                pts.iter().map(|p| (x(p.0), p.2)).collect(),
            )
            .markers(),
        );
        series.push(
            Series::case(
                k,
                format!("slowest{sep}{label}"),
                pts.iter().map(|p| (x(p.0), p.1)).collect(),
            )
            .dash(Dash::Dotted),
        );
        xs.extend(pts.iter().map(|p| x(p.0)));
    }
    let (lo, hi) = range_of(xs.into_iter());
    series.push(
        Series::new("target speed", vec![(lo, target), (hi, target)], PAPER).dash(Dash::Dashed),
    );
    let x_label = if log_x {
        format!("log10 {x_label}")
    } else {
        x_label.to_string()
    };
    save(
        dir,
        "design_map",
        &Figure {
            title: "Passive gait family against the free parameter (stride design)".into(),
            panels: vec![
                Panel::new("speeds the family covers", x_label, "speed (m/s)", series)
                    .legend(Legend::Auto),
            ],
            cols: 1,
            panel_size: (720, 460),
        },
    )
}

/// One line of the regions figure: a controller on a foot, (deviation fraction, recovered
/// fraction) per size.
#[derive(Clone, Debug)]
pub struct RegionCurve {
    /// Legend text.
    pub label: String,
    /// Which controller (its colour).
    pub controller: usize,
    /// Which foot (its line style).
    pub foot: usize,
    /// (deviation, recovered fraction), both fractions.
    pub points: Vec<(f64, f64)>,
}

/// The recovered fraction against the deviation size, one line per controller (colour) and
/// foot (line style), with the paper's claimed threshold as a vertical line.
pub fn fig_regions(
    dir: &Path,
    curves: &[RegionCurve],
    paper_threshold: f64,
) -> Result<Vec<PathBuf>, PaperError> {
    let mut series: Vec<Series> = curves
        .iter()
        .map(|c| {
            Series::new(
                c.label.clone(),
                c.points
                    .iter()
                    .map(|p| (100.0 * p.0, 100.0 * p.1))
                    .collect(),
                PALETTE[c.controller % PALETTE.len()],
            )
            .dash(DASHES[c.foot % DASHES.len()])
        })
        .collect();
    series.push(
        Series::new(
            format!(
                "paper's threshold {:.2} % (0.30 m foot)",
                100.0 * paper_threshold
            ),
            vec![
                (100.0 * paper_threshold, 0.0),
                (100.0 * paper_threshold, 100.0),
            ],
            PAPER,
        )
        .width(1)
        .dash(Dash::Dashed),
    );
    let mut panel = Panel::new(
        "runs back on the gait with the ZMP on the foot and the contact kept",
        "deviation (% of ||x*||)",
        "recovered (% of the random directions)",
        series,
    )
    .y_range(-2.0, 102.0);
    panel.legend = Legend::Auto;
    save(
        dir,
        "fig_regions",
        &Figure {
            title: "Regions of the three stance controllers on a 0.25 m and a 0.30 m foot".into(),
            panels: vec![panel],
            cols: 1,
            panel_size: (760, 440),
        },
    )
}
