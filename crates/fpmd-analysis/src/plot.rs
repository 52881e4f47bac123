//! PNG plots of the results, with error bars and an optional reference curve.
//!
//! Drawn by `plotters` with its bitmap backend only. Text is rasterised by the pure
//! Rust `ab_glyph` from a font embedded in the binary (DejaVu Sans 2.37, Bitstream
//! Vera licence, `fonts/LICENSE-DejaVu.txt`), registered as "sans-serif": no
//! fontconfig, freetype or any other system library, and no font files needed at run
//! time. The font has Greek letters, so labels such as "η(t)" or "ω_z" render.
//!
//! One function per kind of plot: [`profile_plot`] (points with error bars, e.g. a
//! velocity profile with the fitted parabola), [`correlation_plot`] (a line with
//! thinned error bars, e.g. an autocorrelation or the running integral η(t)), and
//! [`rdf_plot`] (g(r) with the ideal-gas line g = 1).

use crate::rdf::RdfResult;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

/// The image size in pixels.
pub const SIZE: (u32, u32) = (900, 650);

/// A failure to draw or write a plot.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlotError(pub String);

impl std::fmt::Display for PlotError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "plot: {}", self.0)
    }
}

impl std::error::Error for PlotError {}

fn fail<E: std::fmt::Display>(e: E) -> PlotError {
    PlotError(e.to_string())
}

/// Title and axis labels: a quantity and its unit, e.g. "y (ℓ)", "v_x (ℓ/τ)" in the
/// reduced units of docs/units.md.
#[derive(Clone, Copy, Debug)]
pub struct Axes<'a> {
    /// The title above the plot.
    pub title: &'a str,
    /// The horizontal axis label.
    pub x_label: &'a str,
    /// The vertical axis label.
    pub y_label: &'a str,
}

/// Measured points, with optional standard errors.
#[derive(Clone, Copy, Debug)]
pub struct Points<'a> {
    /// Abscissae.
    pub x: &'a [f64],
    /// Values.
    pub y: &'a [f64],
    /// Standard errors (error bars of ± one).
    pub err: Option<&'a [f64]>,
    /// The legend entry (empty: none).
    pub label: &'a str,
}

/// A reference curve drawn as a line: a fit, a theory.
#[derive(Clone, Copy)]
pub struct Reference<'a> {
    /// The legend entry.
    pub label: &'a str,
    /// The curve.
    pub f: &'a dyn Fn(f64) -> f64,
}

#[derive(Clone, Copy)]
enum Style {
    Markers,
    Line,
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded font is a valid TrueType file; a failure here is a build bug.
        if plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_err() {
            panic!("the embedded font DejaVuSans.ttf does not parse");
        }
    });
}

fn range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    (lo <= hi).then_some((lo, hi))
}

fn padded((lo, hi): (f64, f64), fraction: f64) -> std::ops::Range<f64> {
    let span = if hi > lo { hi - lo } else { lo.abs().max(1.0) };
    (lo - fraction * span)..(hi + fraction * span)
}

/// A tick label: at most four decimals beyond the tick spacing's, no trailing zeros,
/// and no "−0".
fn tick_label(v: f64, span: f64) -> String {
    let digits = if span > 0.0 && span.is_finite() {
        (2.0 - span.log10().floor()).clamp(0.0, 8.0) as usize
    } else {
        2
    };
    let mut t = format!("{v:.digits$}");
    if t.contains('.') {
        t = t.trim_end_matches('0').trim_end_matches('.').to_string();
    }
    if t.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
        return "0".into();
    }
    t.replace('-', "−")
}

/// How an entry of the legend is drawn.
#[derive(Clone, Copy)]
enum Mark {
    Dot(RGBColor),
    Line(RGBColor, u32),
}

/// The legend, in a strip of its own below the chart, so that it covers no data.
fn draw_legend(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    entries: &[(Mark, String)],
) -> Result<(), PlotError> {
    let style = TextStyle::from((FAMILY, 18).into_font()).color(&BLACK);
    let mut x = 110;
    let y = 22;
    for (mark, label) in entries {
        match *mark {
            Mark::Dot(c) => area.draw(&Circle::new((x + 10, y), 4, c.filled())).map_err(fail)?,
            Mark::Line(c, w) => area
                .draw(&PathElement::new([(x, y), (x + 24, y)], c.stroke_width(w)))
                .map_err(fail)?,
        }
        area.draw(&Text::new(label.as_str(), (x + 32, y - 10), style.clone()))
            .map_err(fail)?;
        let (w, _) = area.estimate_text_size(label, &style).map_err(fail)?;
        x += 32 + w as i32 + 36;
    }
    Ok(())
}

fn draw(
    path: &Path,
    axes: &Axes<'_>,
    data: &Points<'_>,
    reference: Option<&Reference<'_>>,
    style: Style,
    baseline: Option<(f64, &str)>,
) -> Result<(), PlotError> {
    assert_eq!(data.x.len(), data.y.len(), "plot: x and y of unequal length");
    if let Some(e) = data.err {
        assert_eq!(e.len(), data.y.len(), "plot: one error per point");
    }
    register_font();
    let err_at = |i: usize| data.err.map_or(0.0, |e| if e[i].is_finite() { e[i] } else { 0.0 });
    let finite: Vec<usize> = (0..data.x.len())
        .filter(|&i| data.x[i].is_finite() && data.y[i].is_finite())
        .collect();
    let x_range = range(finite.iter().map(|&i| data.x[i])).ok_or_else(|| PlotError("no finite points".into()))?;
    let samples = 400;
    let curve: Vec<(f64, f64)> = reference.map_or(Vec::new(), |r| {
        (0..=samples)
            .map(|k| {
                let x = x_range.0 + (x_range.1 - x_range.0) * k as f64 / samples as f64;
                (x, (r.f)(x))
            })
            .filter(|p| p.1.is_finite())
            .collect()
    });
    let y_values = finite
        .iter()
        .flat_map(|&i| [data.y[i] - err_at(i), data.y[i] + err_at(i)])
        .chain(curve.iter().map(|p| p.1))
        .chain(baseline.map(|b| b.0));
    let y_range = range(y_values).ok_or_else(|| PlotError("no finite values".into()))?;

    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(fail)?;
    let has_legend = !data.label.is_empty() || reference.is_some() || baseline.is_some();
    let (upper, strip) = root.split_vertically(SIZE.1 - if has_legend { 50 } else { 0 });
    let x_span = padded(x_range, 0.02);
    let y_span = padded(y_range, 0.06);
    let (dx, dy) = (x_span.end - x_span.start, y_span.end - y_span.start);
    let mut chart = ChartBuilder::on(&upper)
        .caption(axes.title, (FAMILY, 26))
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(85)
        .build_cartesian_2d(x_span, y_span)
        .map_err(fail)?;
    chart
        .configure_mesh()
        .x_desc(axes.x_label)
        .y_desc(axes.y_label)
        .axis_desc_style((FAMILY, 20))
        .label_style((FAMILY, 16))
        .light_line_style(WHITE)
        .x_label_formatter(&|v| tick_label(*v, dx))
        .y_label_formatter(&|v| tick_label(*v, dy))
        .draw()
        .map_err(fail)?;

    let color = BLUE;
    let mut legend: Vec<(Mark, String)> = vec![];
    if let Some((level, label)) = baseline {
        let (x0, x1) = x_range;
        chart
            .draw_series(LineSeries::new(
                [(x0, level), (x1, level)],
                BLACK.mix(0.5).stroke_width(1),
            ))
            .map_err(fail)?;
        legend.push((Mark::Line(RGBColor(128, 128, 128), 1), label.to_string()));
    }
    let points: Vec<(f64, f64)> = finite.iter().map(|&i| (data.x[i], data.y[i])).collect();
    match style {
        Style::Markers => chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 3, color.filled())))
            .map_err(fail)?,
        Style::Line => chart
            .draw_series(LineSeries::new(points.iter().copied(), color.stroke_width(2)))
            .map_err(fail)?,
    };
    if !data.label.is_empty() {
        let mark = match style {
            Style::Markers => Mark::Dot(color),
            Style::Line => Mark::Line(color, 2),
        };
        legend.push((mark, data.label.to_string()));
    }
    if data.err.is_some() {
        // At most about 60 error bars, so that a long correlation function stays legible.
        let stride = match style {
            Style::Markers => 1,
            Style::Line => finite.len().div_ceil(60).max(1),
        };
        chart
            .draw_series(finite.iter().step_by(stride).map(|&i| {
                let (x, y, e) = (data.x[i], data.y[i], err_at(i));
                ErrorBar::new_vertical(x, y - e, y, y + e, color.stroke_width(1), 8)
            }))
            .map_err(fail)?;
    }
    if let Some(r) = reference {
        chart
            .draw_series(LineSeries::new(curve, RED.stroke_width(2)))
            .map_err(fail)?;
        legend.push((Mark::Line(RED, 2), r.label.to_string()));
    }
    if has_legend {
        draw_legend(&strip, &legend)?;
    }
    root.present().map_err(fail)?;
    Ok(())
}

/// A profile: points with error bars, and an optional reference curve (the fitted
/// parabola, the imposed shear line).
pub fn profile_plot(
    path: &Path,
    axes: &Axes<'_>,
    data: &Points<'_>,
    reference: Option<&Reference<'_>>,
) -> Result<(), PlotError> {
    draw(path, axes, data, reference, Style::Markers, None)
}

/// A function of time, such as a correlation function or the running integral η(t):
/// a line with thinned error bars, and an optional reference curve (an exponential
/// fit, a kinetic-theory value).
pub fn correlation_plot(
    path: &Path,
    axes: &Axes<'_>,
    data: &Points<'_>,
    reference: Option<&Reference<'_>>,
) -> Result<(), PlotError> {
    draw(path, axes, data, reference, Style::Line, None)
}

/// g(r) of all particles with its error bars and the ideal-gas line g = 1.
pub fn rdf_plot(path: &Path, title: &str, rdf: &RdfResult) -> Result<(), PlotError> {
    let g: Vec<f64> = rdf.g.iter().map(|e| e.mean).collect();
    let err: Vec<f64> = rdf.g.iter().map(|e| e.stderr).collect();
    let axes = Axes {
        title,
        x_label: "r (ℓ)",
        y_label: "g(r)",
    };
    let data = Points {
        x: &rdf.r,
        y: &g,
        err: Some(&err),
        label: "g(r)",
    };
    draw(path, &axes, &data, None, Style::Line, Some((1.0, "ideal gas")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_have_no_negative_zero_and_no_trailing_zeros() {
        assert_eq!(tick_label(-0.0, 1.0), "0");
        assert_eq!(tick_label(-1e-17, 0.5), "0");
        assert_eq!(tick_label(-0.25, 1.0), "−0.25");
        assert_eq!(tick_label(0.5, 1.0), "0.5");
        assert_eq!(tick_label(3.0, 10.0), "3");
        assert_eq!(tick_label(1.2345, 0.01), "1.2345");
        assert_eq!(tick_label(150.0, 400.0), "150");
    }
}
