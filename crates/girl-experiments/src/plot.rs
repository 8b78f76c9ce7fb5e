//! Figures: every plot is written twice, as SVG and as PNG, through `plotters`.
//!
//! No system font is ever looked up: `plotters` is built without its font-kit backend, and text
//! is rasterized by `ab_glyph` from DejaVu Sans embedded in the binary (the `dejavu` crate), so
//! PNG labels render on a bare machine. SVG files name the `sans-serif` family and leave the
//! glyphs to the viewer.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::{ExperimentError, Result};

/// Width and height in pixels of one panel.
pub const PANEL_SIZE: (u32, u32) = (560, 440);

/// Colours of the five estimators (R, RB, G, GB, eNAC) and extra series.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(228, 26, 28),
    RGBColor(255, 127, 0),
    RGBColor(77, 175, 74),
    RGBColor(55, 126, 184),
    RGBColor(152, 78, 163),
    RGBColor(0, 0, 0),
    RGBColor(166, 86, 40),
    RGBColor(110, 110, 110),
];

const FONT: &str = "sans-serif";

/// Registers the embedded font with `plotters` (once per process).
fn ensure_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // DejaVu Sans is a valid TrueType font; registration cannot fail for it.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

/// One point of a curve with a symmetric error bar (`err = 0`: no bar).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// Abscissa.
    pub x: f64,
    /// Ordinate.
    pub y: f64,
    /// Half-length of the error bar.
    pub err: f64,
}

/// A curve of a [`LogPanel`].
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Colour.
    pub color: RGBColor,
    /// Dashed instead of solid.
    pub dashed: bool,
    /// The points, in increasing `x`.
    pub points: Vec<Point>,
}

/// One panel with logarithmic `x` and `y` axes.
#[derive(Debug, Clone, PartialEq)]
pub struct LogPanel {
    /// Panel title.
    pub title: String,
    /// Label of the `x` axis.
    pub x_label: String,
    /// Label of the `y` axis.
    pub y_label: String,
    /// The curves.
    pub series: Vec<Series>,
}

fn plot_err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> ExperimentError + '_ {
    move |e| ExperimentError::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Writes `stem.svg` and `stem.png`: `panels` side by side under `caption`, each with its own
/// `y` range, and one legend for all panels in a strip below them (outside the data). Returns
/// both paths.
pub fn write_log_panels(stem: &Path, caption: &str, panels: &[LogPanel]) -> Result<Vec<PathBuf>> {
    write_panels(stem, caption, panels, false)
}

/// As [`write_log_panels`], with one `y` range shared by every panel, so that levels compare
/// across panels (Table 1: PGIRL against GIRL).
pub fn write_log_panels_shared_y(
    stem: &Path,
    caption: &str,
    panels: &[LogPanel],
) -> Result<Vec<PathBuf>> {
    write_panels(stem, caption, panels, true)
}

fn write_panels(
    stem: &Path,
    caption: &str,
    panels: &[LogPanel],
    shared_y: bool,
) -> Result<Vec<PathBuf>> {
    ensure_font();
    let entries = legend_entries(panels);
    let per_row = legend_per_row(panels.len(), &entries);
    let rows = entries.len().div_ceil(per_row) as u32;
    let size = (
        PANEL_SIZE.0 * panels.len().max(1) as u32,
        PANEL_SIZE.1 + 40 + LEGEND_ROW * rows + 8,
    );
    let (svg, png) = paths(stem)?;
    draw_log_panels(
        SVGBackend::new(&svg, size).into_drawing_area(),
        caption,
        panels,
        shared_y,
        &entries,
        per_row,
    )
    .map_err(plot_err(&svg))?;
    draw_log_panels(
        BitMapBackend::new(&png, size).into_drawing_area(),
        caption,
        panels,
        shared_y,
        &entries,
        per_row,
    )
    .map_err(plot_err(&png))?;
    Ok(vec![svg, png])
}

/// Height in pixels of one row of the legend strip.
const LEGEND_ROW: u32 = 22;

/// Entries per legend row: as many columns as fit the figure's width for the longest label
/// (a 34 px sample and about 7.5 px per character at 13 px).
fn legend_per_row(panels: usize, entries: &[(String, RGBColor, bool)]) -> usize {
    let longest = entries
        .iter()
        .map(|(l, _, _)| l.chars().count())
        .max()
        .unwrap_or(1);
    let width = (PANEL_SIZE.0 * panels.max(1) as u32) as usize;
    (width / (44 + longest * 15 / 2)).clamp(1, entries.len().max(1))
}

/// The distinct `(label, colour, dashed)` of every series, in order of first appearance.
fn legend_entries(panels: &[LogPanel]) -> Vec<(String, RGBColor, bool)> {
    let mut out: Vec<(String, RGBColor, bool)> = Vec::new();
    for s in panels.iter().flat_map(|p| p.series.iter()) {
        if !s.label.is_empty() && !out.iter().any(|(l, _, _)| *l == s.label) {
            out.push((s.label.clone(), s.color, s.dashed));
        }
    }
    out
}

fn paths(stem: &Path) -> Result<(PathBuf, PathBuf)> {
    if let Some(parent) = stem.parent() {
        std::fs::create_dir_all(parent).map_err(|source| ExperimentError::Io {
            path: parent.to_path_buf(),
            source,
        })?;
    }
    Ok((stem.with_extension("svg"), stem.with_extension("png")))
}

/// The positive range covering `values`, widened by `factor` on each side (log axes); a range
/// narrower than a factor 2 is widened to 2 around its geometric middle.
fn log_range(values: impl Iterator<Item = f64>, factor: f64) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return (0.1, 10.0);
    }
    let (lo, hi) = if hi / lo < 2.0 {
        let mid = (lo * hi).sqrt();
        (mid / 2f64.sqrt(), mid * 2f64.sqrt())
    } else {
        (lo, hi)
    };
    (lo / factor, hi * factor)
}

/// Tick positions of a log axis over `[lo, hi]`: `(labelled, unlabelled)`. Every decade
/// `10^k` inside is labelled; when fewer than three decades are inside, the minor ticks
/// `2·10^k` and `5·10^k` are labelled too, and when even that gives fewer than three labels,
/// every `m·10^k` (`m = 1..9`). The other `m·10^k` are unlabelled grid lines.
pub fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    if !(lo > 0.0 && hi > lo && hi.is_finite()) {
        return (vec![], vec![]);
    }
    let (k0, k1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let inside = |v: &f64| *v >= lo * (1.0 - 1e-12) && *v <= hi * (1.0 + 1e-12);
    let at = |ms: &[f64]| -> Vec<f64> {
        (k0..=k1)
            // m / 10^|k| for negative k: correctly rounded (0.02, not 0.020000000000000004).
            .flat_map(|k| {
                ms.iter().map(move |m| {
                    if k < 0 {
                        m / 10f64.powi(-k)
                    } else {
                        m * 10f64.powi(k)
                    }
                })
            })
            .filter(inside)
            .collect()
    };
    let all = at(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
    let mut labelled = at(&[1.0]);
    if labelled.len() < 3 {
        labelled = at(&[1.0, 2.0, 5.0]);
    }
    if labelled.len() < 3 {
        labelled = all.clone();
    }
    let light = all
        .into_iter()
        .filter(|v| !labelled.iter().any(|l| (l / v - 1.0).abs() < 1e-9))
        .collect();
    (labelled, light)
}

/// Formats a tick of a log axis: plain for 0.01 ≤ |v| < 1e4, scientific otherwise.
fn log_tick(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if (0.01..1e4).contains(&a) {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        // m·10^k with a superscript exponent: 1e-4 → "10⁻⁴", 2e-4 → "2·10⁻⁴".
        let k = a.log10().floor() as i32;
        let m = (v / 10f64.powi(k) * 1e6).round() / 1e6;
        let sup: String = k
            .to_string()
            .chars()
            .map(|c| match c {
                '-' => '⁻',
                d => ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'][d as usize - '0' as usize],
            })
            .collect();
        if m == 1.0 {
            format!("10{sup}")
        } else {
            format!("{m}·10{sup}")
        }
    }
}

fn draw_log_panels<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    caption: &str,
    panels: &[LogPanel],
    shared_y: bool,
    entries: &[(String, RGBColor, bool)],
    per_row: usize,
) -> std::result::Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let root = root.titled(caption, (FONT, 20)).map_err(e)?;
    let rows = entries.len().div_ceil(per_row) as u32;
    let h = root.dim_in_pixel().1;
    let (plots, legend) = root.split_vertically(h.saturating_sub(LEGEND_ROW * rows + 8));
    let areas = plots.split_evenly((1, panels.len().max(1)));
    let y_of = |ps: &mut dyn Iterator<Item = &Point>| -> (f64, f64) {
        let pts: Vec<&Point> = ps.collect();
        let y_lo = pts
            .iter()
            .map(|p| if p.y - p.err > 0.0 { p.y - p.err } else { p.y });
        let (y0, _) = log_range(y_lo, 1.25);
        let (_, y1) = log_range(pts.iter().map(|p| p.y + p.err), 1.25);
        (y0, y1)
    };
    let shared = y_of(
        &mut panels
            .iter()
            .flat_map(|p| p.series.iter().flat_map(|s| s.points.iter())),
    );
    for (area, panel) in areas.iter().zip(panels) {
        let points = || panel.series.iter().flat_map(|s| s.points.iter());
        let (x0, x1) = log_range(points().map(|p| p.x), 1.15);
        let (y0, y1) = if shared_y {
            shared
        } else {
            y_of(&mut points())
        };
        let (xb, xl) = log_ticks(x0, x1);
        let (yb, yl) = log_ticks(y0, y1);
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, (FONT, 17))
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(62)
            .build_cartesian_2d(
                (x0..x1)
                    .log_scale()
                    .with_key_points(xb)
                    .with_light_points(xl),
                (y0..y1)
                    .log_scale()
                    .with_key_points(yb)
                    .with_light_points(yl),
            )
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(panel.x_label.as_str())
            .y_desc(panel.y_label.as_str())
            .x_label_formatter(&|v| log_tick(*v))
            .y_label_formatter(&|v| log_tick(*v))
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 14))
            .light_line_style(RGBColor(242, 242, 242))
            .bold_line_style(RGBColor(205, 205, 205))
            .draw()
            .map_err(e)?;
        // Shaded ± s.e. bands first, so that every line is drawn over them.
        for s in &panel.series {
            let band: Vec<&Point> = s.points.iter().filter(|p| p.y > 0.0).collect();
            if band.len() >= 2 && band.iter().any(|p| p.err > 0.0) {
                let mut poly: Vec<(f64, f64)> =
                    band.iter().map(|p| (p.x, (p.y + p.err).min(y1))).collect();
                poly.extend(
                    band.iter()
                        .rev()
                        .map(|p| (p.x, (p.y - p.err).max(y0).min(p.y))),
                );
                chart
                    .draw_series(std::iter::once(Polygon::new(
                        poly,
                        s.color.mix(0.16).filled(),
                    )))
                    .map_err(e)?;
            }
        }
        for s in &panel.series {
            let style = ShapeStyle::from(&s.color).stroke_width(2);
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|p| p.y > 0.0)
                .map(|p| (p.x, p.y))
                .collect();
            if s.dashed {
                chart
                    .draw_series(DashedLineSeries::new(pts.clone(), 7, 4, style))
                    .map_err(e)?;
            } else {
                chart
                    .draw_series(LineSeries::new(pts.clone(), style))
                    .map_err(e)?;
            }
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 3, s.color.filled())))
                .map_err(e)?;
            let bar = ShapeStyle::from(&s.color).stroke_width(1);
            chart
                .draw_series(
                    s.points
                        .iter()
                        .filter(|p| p.err > 0.0 && p.y > 0.0)
                        .map(|p| {
                            let lo = if p.y - p.err > y0 { p.y - p.err } else { y0 };
                            PathElement::new(vec![(p.x, lo), (p.x, p.y + p.err)], bar)
                        }),
                )
                .map_err(e)?;
        }
    }
    // The legend strip, below the panels: a line sample and the label per entry.
    let (w, _) = legend.dim_in_pixel();
    let col = (w as usize / per_row.max(1)) as i32;
    for (i, (label, color, dashed)) in entries.iter().enumerate() {
        let (r, c) = ((i / per_row) as i32, (i % per_row) as i32);
        let (x, y) = (
            c * col + 20,
            r * LEGEND_ROW as i32 + LEGEND_ROW as i32 / 2 + 2,
        );
        let style = ShapeStyle::from(color).stroke_width(2);
        if *dashed {
            for k in 0..3 {
                legend
                    .draw(&PathElement::new(
                        vec![(x + 10 * k, y), (x + 10 * k + 6, y)],
                        style,
                    ))
                    .map_err(e)?;
            }
        } else {
            legend
                .draw(&PathElement::new(vec![(x, y), (x + 26, y)], style))
                .map_err(e)?;
        }
        legend
            .draw(&Circle::new((x + 13, y), 3, color.filled()))
            .map_err(e)?;
        legend
            .draw(&Text::new(
                label.as_str(),
                (x + 34, y - 7),
                (FONT, 13).into_font().color(&BLACK),
            ))
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// A straight line of [`XyPlot`] through `(x, y)` points.
#[derive(Debug, Clone, PartialEq)]
pub struct XyLine {
    /// Legend text (empty: no legend entry).
    pub label: String,
    /// Colour.
    pub color: RGBColor,
    /// Dashed instead of solid.
    pub dashed: bool,
    /// Stroke width in pixels.
    pub width: u32,
    /// The vertices.
    pub points: Vec<(f64, f64)>,
}

/// A linear-axes plot with an optional inset (Fig. 1).
#[derive(Debug, Clone, PartialEq)]
pub struct XyPlot {
    /// Caption above the plot.
    pub caption: String,
    /// Label of the `x` axis.
    pub x_label: String,
    /// Label of the `y` axis.
    pub y_label: String,
    /// Visible `x` range.
    pub x_range: (f64, f64),
    /// Visible `y` range.
    pub y_range: (f64, f64),
    /// Curves, drawn in order.
    pub lines: Vec<XyLine>,
    /// Highlighted points (filled circles) with legend text.
    pub markers: Vec<(String, RGBColor, (f64, f64))>,
    /// An inset in the lower-left corner of the plotting area (clear of the axes and their
    /// labels): its own ranges, curves, and a rectangle (the main panel's region) drawn on it.
    pub inset: Option<Box<XyPlot>>,
}

/// Writes `stem.svg` and `stem.png` of `plot`. Returns both paths.
pub fn write_xy_plot(stem: &Path, plot: &XyPlot, size: (u32, u32)) -> Result<Vec<PathBuf>> {
    ensure_font();
    let (svg, png) = paths(stem)?;
    draw_xy(SVGBackend::new(&svg, size).into_drawing_area(), plot, size).map_err(plot_err(&svg))?;
    draw_xy(
        BitMapBackend::new(&png, size).into_drawing_area(),
        plot,
        size,
    )
    .map_err(plot_err(&png))?;
    Ok(vec![svg, png])
}

fn draw_xy<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    plot: &XyPlot,
    size: (u32, u32),
) -> std::result::Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    draw_xy_chart(&root, plot, true)?;
    if let Some(inset) = &plot.inset {
        // Inside the main plotting area (left edge 14 + 72 px, bottom 14 + 46 px above the
        // figure's bottom), 12 px clear of the axes, so no tick label is covered.
        let (w, h) = (size.0 * 36 / 100, size.1 * 36 / 100);
        let area = root
            .clone()
            .shrink((14 + 72 + 12, size.1 - h - (14 + 46 + 12)), (w, h));
        area.fill(&WHITE).map_err(e)?;
        draw_xy_chart(&area, inset, false)?;
        // The zoomed region of the main panel, as a rectangle on the inset.
        let mut chart = ChartBuilder::on(&area)
            .margin(6)
            .x_label_area_size(22)
            .y_label_area_size(40)
            .build_cartesian_2d(
                inset.x_range.0..inset.x_range.1,
                inset.y_range.0..inset.y_range.1,
            )
            .map_err(e)?;
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [
                    (plot.x_range.0, plot.y_range.0),
                    (plot.x_range.1, plot.y_range.1),
                ],
                ShapeStyle::from(&RED).stroke_width(2),
            )))
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

fn draw_xy_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    plot: &XyPlot,
    main: bool,
) -> std::result::Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let mut builder = ChartBuilder::on(area);
    if main {
        builder
            .caption(&plot.caption, (FONT, 18))
            .margin(14)
            .x_label_area_size(46)
            .y_label_area_size(72);
    } else {
        builder
            .margin(6)
            .x_label_area_size(22)
            .y_label_area_size(40);
    }
    let mut chart = builder
        .build_cartesian_2d(
            plot.x_range.0..plot.x_range.1,
            plot.y_range.0..plot.y_range.1,
        )
        .map_err(e)?;
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(215, 215, 215));
    if main {
        mesh.x_desc(plot.x_label.as_str())
            .y_desc(plot.y_label.as_str())
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 14));
    } else {
        mesh.label_style((FONT, 9)).x_labels(4).y_labels(4);
    }
    mesh.draw().map_err(e)?;
    let (x0, x1) = plot.x_range;
    let (y0, y1) = plot.y_range;
    for line in &plot.lines {
        let style = ShapeStyle::from(&line.color).stroke_width(line.width);
        let mut labelled = false;
        for piece in clip_polyline(&line.points, (x0, x1), (y0, y1)) {
            let anno = if line.dashed {
                chart
                    .draw_series(DashedLineSeries::new(piece, 8, 5, style))
                    .map_err(e)?
            } else {
                chart
                    .draw_series(LineSeries::new(piece, style))
                    .map_err(e)?
            };
            if main && !line.label.is_empty() && !labelled {
                labelled = true;
                // A dashed legend sample is two short strokes; a solid one, one long stroke.
                let gap = if line.dashed { (9, 13) } else { (22, 22) };
                anno.label(line.label.as_str()).legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(0, 0), (gap.0, 0)], style)
                        + PathElement::new(vec![(gap.1, 0), (22, 0)], style)
                });
            }
        }
    }
    for (label, color, p) in &plot.markers {
        let anno = chart
            .draw_series(std::iter::once(Circle::new(*p, 5, color.filled())))
            .map_err(e)?;
        if main && !label.is_empty() {
            let color = *color;
            anno.label(label.as_str())
                .legend(move |(x, y)| Circle::new((x + 11, y), 5, color.filled()));
        }
    }
    if main {
        chart
            .configure_series_labels()
            .label_font((FONT, 12))
            .background_style(WHITE.mix(0.9))
            .border_style(RGBColor(160, 160, 160))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(e)?;
    }
    Ok(())
}

/// Splits a polyline into the runs of consecutive vertices inside the box (a segment leaving the
/// box is cut at its boundary, so lines end at the panel's edge rather than spilling over).
fn clip_polyline(
    points: &[(f64, f64)],
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> Vec<Vec<(f64, f64)>> {
    let inside = |p: &(f64, f64)| p.0 >= x0 && p.0 <= x1 && p.1 >= y0 && p.1 <= y1;
    let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    for w in points.windows(2) {
        if let Some((a, b)) = clip_segment(w[0], w[1], (x0, x1), (y0, y1)) {
            if current.last() != Some(&a) {
                if !current.is_empty() {
                    runs.push(std::mem::take(&mut current));
                }
                current.push(a);
            }
            current.push(b);
            if !inside(&w[1]) {
                runs.push(std::mem::take(&mut current));
            }
        } else if !current.is_empty() {
            runs.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        runs.push(current);
    }
    runs
}

/// Liang–Barsky clipping of the segment `a → b` to the box.
fn clip_segment(
    a: (f64, f64),
    b: (f64, f64),
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-dx, a.0 - x0),
        (dx, x1 - a.0),
        (-dy, a.1 - y0),
        (dy, y1 - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    Some((
        (a.0 + t0 * dx, a.1 + t0 * dy),
        (a.0 + t1 * dx, a.1 + t1 * dy),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_keeps_the_inside_and_cuts_at_the_edge() {
        let runs = clip_polyline(
            &[(-1.0, 0.5), (0.5, 0.5), (2.0, 0.5)],
            (0.0, 1.0),
            (0.0, 1.0),
        );
        assert_eq!(runs, vec![vec![(0.0, 0.5), (0.5, 0.5), (1.0, 0.5)]]);
        assert!(clip_polyline(&[(2.0, 2.0), (3.0, 3.0)], (0.0, 1.0), (0.0, 1.0)).is_empty());
    }

    #[test]
    fn ticks_and_ranges() {
        assert_eq!(log_tick(100.0), "100");
        assert_eq!(log_tick(0.05), "0.05");
        assert_eq!(log_tick(1e-4), "10⁻⁴");
        assert_eq!(log_tick(2e-4), "2·10⁻⁴");
        assert_eq!(log_tick(3e4), "3·10⁴");
        let (lo, hi) = log_range([10.0, 1000.0].into_iter(), 1.0);
        assert_eq!((lo, hi), (10.0, 1000.0));
        // Every decade inside is labelled; a range of one decade gets 2 and 5 as well, and a
        // narrower one every m·10^k.
        let (b, l) = log_ticks(0.015, 1.2);
        assert_eq!(b, vec![0.02, 0.05, 0.1, 0.2, 0.5, 1.0]);
        assert!(l.contains(&0.03) && !l.contains(&0.1));
        let (b, _) = log_ticks(0.005, 12.0);
        assert_eq!(b, vec![0.01, 0.1, 1.0, 10.0]);
        let (b, _) = log_ticks(55.0, 330.0);
        assert_eq!(b, vec![60.0, 70.0, 80.0, 90.0, 100.0, 200.0, 300.0]);
    }

    fn panel(points: &[(f64, f64, f64)]) -> LogPanel {
        LogPanel {
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            series: vec![Series {
                label: "series A".into(),
                color: PALETTE[0],
                dashed: false,
                points: points
                    .iter()
                    .map(|&(x, y, err)| Point { x, y, err })
                    .collect(),
            }],
        }
    }

    /// The SVG carries a tick label on every decade the data span (and minor labels where the
    /// data span less than a decade), and the legend below the panels.
    #[test]
    fn svg_has_the_expected_tick_labels() {
        let dir = std::env::temp_dir().join(format!("girl-plot-{}", std::process::id()));
        let stem = dir.join("ticks");
        let files = write_log_panels(
            &stem,
            "caption",
            &[
                panel(&[
                    (10.0, 0.019, 0.002),
                    (100.0, 0.2, 0.02),
                    (1000.0, 0.9, 0.05),
                ]),
                panel(&[(10.0, 70.0, 5.0), (100.0, 80.0, 4.0), (300.0, 274.0, 3.0)]),
            ],
        )
        .unwrap();
        let svg = std::fs::read_to_string(&files[0]).unwrap();
        let has = |t: &str| svg.contains(&format!(">{t}<")) || svg.contains(&format!(">\n{t}\n<"));
        for t in [
            "10", "100", "1000", "0.1", "0.02", "0.05", "0.5", "1", "60", "70", "80", "200", "300",
        ] {
            assert!(has(t), "no tick label {t}");
        }
        assert!(has("series A"), "legend");
        assert!(files[1].exists());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
