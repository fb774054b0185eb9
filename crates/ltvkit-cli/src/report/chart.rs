//! A small line-chart description and its rendering with plotters to SVG text and PNG files.
//!
//! Non-finite points, and non-positive points on a logarithmic axis, cannot be drawn: they split
//! the line (an isolated point becomes a marker) and never cause an error or a panic.

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::combinators::IntoLogRange;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::format::csv_value;

/// The bundled font (DejaVu Sans, Bitstream Vera licence, see assets/), so PNG text renders on
/// machines without system fonts.
static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Registers the bundled font as plotters' `sans-serif` family once per process.
pub fn register_font() -> Result<(), String> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err("the bundled font DejaVuSans.ttf could not be loaded".to_string())
    }
}

/// Line style of a series.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stroke {
    Solid,
    Dashed,
}

/// One named line.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub stroke: Stroke,
    /// Index into the palette; `None` draws black.
    pub color: Option<usize>,
}

impl Series {
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>, color: usize) -> Self {
        Series {
            label: label.into(),
            points,
            stroke: Stroke::Solid,
            color: Some(color),
        }
    }
}

/// Where the legend goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Legend {
    UpperRight,
    LowerRight,
    UpperLeft,
}

/// One set of axes.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    pub title: Option<String>,
    pub x_label: String,
    pub y_label: String,
    pub x_log: bool,
    pub y_log: bool,
    pub series: Vec<Series>,
    /// Dashed vertical lines (e.g. reconfiguration instants), in x units.
    pub vlines: Vec<f64>,
    pub legend: Legend,
}

impl Panel {
    pub fn new(x_label: impl Into<String>, y_label: impl Into<String>) -> Self {
        Panel {
            title: None,
            x_label: x_label.into(),
            y_label: y_label.into(),
            x_log: false,
            y_log: false,
            series: Vec::new(),
            vlines: Vec::new(),
            legend: Legend::UpperRight,
        }
    }
}

/// A figure: a title and panels stacked vertically.
#[derive(Debug, Clone, PartialEq)]
pub struct Chart {
    pub title: String,
    pub panels: Vec<Panel>,
}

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

const WIDTH: u32 = 800;

/// Pixel size: 800 wide, 500 high for one panel, 270 more per extra panel.
pub fn size(chart: &Chart) -> (u32, u32) {
    let extra = chart.panels.len().saturating_sub(1) as u32;
    (WIDTH, 500 + 270 * extra)
}

fn drawable(v: f64, log: bool) -> bool {
    v.is_finite() && (!log || v > 0.0)
}

/// Axis range over the drawable values, padded; a default when there are none.
fn axis_range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| drawable(*v, log)) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        return if log { (0.1, 10.0) } else { (0.0, 1.0) };
    }
    if log {
        let (a, b) = (lo.log10(), hi.log10());
        let pad = if b - a < 1e-12 { 0.5 } else { 0.04 * (b - a) };
        (10f64.powf(a - pad), 10f64.powf(b + pad))
    } else {
        let span = hi - lo;
        let pad = if span <= 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
            lo.abs().max(1.0) * 0.1
        } else {
            0.04 * span
        };
        (lo - pad, hi + pad)
    }
}

/// Tick labels: plain decimals in a middle range, short scientific notation outside it.
fn tick(v: &f64) -> String {
    let v = *v;
    let a = v.abs();
    if a == 0.0 {
        "0".to_string()
    } else if (1e-2..1e4).contains(&a) {
        let s = format!("{v:.3}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    } else {
        format!("{v:.0e}")
    }
}

fn color(c: Option<usize>) -> RGBColor {
    match c {
        Some(i) => PALETTE[i % PALETTE.len()],
        None => BLACK,
    }
}

/// Runs of consecutive drawable points.
fn segments(points: &[(f64, f64)], x_log: bool, y_log: bool) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut current = Vec::new();
    for &(x, y) in points {
        if drawable(x, x_log) && drawable(y, y_log) {
            current.push((x, y));
        } else if !current.is_empty() {
            out.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        out.push(current);
    }
    out
}

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
) -> Result<(), String> {
    let xs = panel
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0));
    let ys = panel
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1));
    let (x0, x1) = axis_range(xs, panel.x_log);
    let (y0, y1) = axis_range(ys, panel.y_log);
    match (panel.x_log, panel.y_log) {
        (false, false) => draw_in(area, panel, x0..x1, y0..y1, (y0, y1)),
        (true, false) => draw_in(area, panel, (x0..x1).log_scale(), y0..y1, (y0, y1)),
        (false, true) => draw_in(area, panel, x0..x1, (y0..y1).log_scale(), (y0, y1)),
        (true, true) => draw_in(
            area,
            panel,
            (x0..x1).log_scale(),
            (y0..y1).log_scale(),
            (y0, y1),
        ),
    }
}

fn draw_in<DB, X, Y>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    x: X,
    y: Y,
    (y0, y1): (f64, f64),
) -> Result<(), String>
where
    DB: DrawingBackend,
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(72);
    if let Some(title) = &panel.title {
        builder.caption(title, ("sans-serif", 17));
    }
    let mut chart = builder.build_cartesian_2d(x, y).map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;

    let (xr0, xr1) = {
        let r = chart.x_range();
        (r.start, r.end)
    };
    let grey = RGBColor(90, 90, 90);
    for &t in &panel.vlines {
        if t.is_finite() && t >= xr0.min(xr1) && t <= xr0.max(xr1) {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(t, y0), (t, y1)],
                    6,
                    4,
                    grey.stroke_width(1),
                ))
                .map_err(err)?;
        }
    }

    let mut any_label = false;
    for s in &panel.series {
        let c = color(s.color);
        let style = c.stroke_width(2);
        let mut labelled = false;
        for seg in segments(&s.points, panel.x_log, panel.y_log) {
            let annotation = if seg.len() == 1 {
                chart
                    .draw_series(seg.iter().map(|&p| Circle::new(p, 3, c.filled())))
                    .map_err(err)?
            } else {
                match s.stroke {
                    Stroke::Solid => chart
                        .draw_series(LineSeries::new(seg.iter().copied(), style))
                        .map_err(err)?,
                    Stroke::Dashed => chart
                        .draw_series(DashedLineSeries::new(seg.iter().copied(), 8, 5, style))
                        .map_err(err)?,
                }
            };
            if !labelled && !s.label.is_empty() {
                annotation
                    .label(s.label.as_str())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
                labelled = true;
                any_label = true;
            }
        }
        if !labelled && !s.label.is_empty() {
            // Nothing drawable: keep the legend entry and say so.
            chart
                .draw_series(LineSeries::new(std::iter::empty::<(f64, f64)>(), style))
                .map_err(err)?
                .label(format!("{} (no drawable data)", s.label))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
            any_label = true;
        }
    }
    if any_label {
        let position = match panel.legend {
            Legend::UpperRight => SeriesLabelPosition::UpperRight,
            Legend::LowerRight => SeriesLabelPosition::LowerRight,
            Legend::UpperLeft => SeriesLabelPosition::UpperLeft,
        };
        chart
            .configure_series_labels()
            .position(position)
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

fn draw_chart<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    chart: &Chart,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(err)?;
    let body = root.titled(&chart.title, ("sans-serif", 20)).map_err(err)?;
    if !chart.panels.is_empty() {
        let areas = body.split_evenly((chart.panels.len(), 1));
        for (area, panel) in areas.iter().zip(&chart.panels) {
            draw_panel(area, panel)?;
        }
    }
    root.present().map_err(err)?;
    Ok(())
}

/// The chart as SVG text.
pub fn svg(chart: &Chart) -> Result<String, String> {
    register_font()?;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, size(chart)).into_drawing_area();
        draw_chart(root, chart)?;
    }
    Ok(out)
}

/// Renders the chart as a PNG file at `path` (the encoder picks the format from the extension,
/// which must be `.png`).
pub fn png(chart: &Chart, path: &Path) -> Result<(), String> {
    register_font()?;
    let root = BitMapBackend::new(path, size(chart)).into_drawing_area();
    draw_chart(root, chart)
}

/// The plotted numbers in long form: `panel,series,x,y` (panel = its y label).
pub fn data_csv(chart: &Chart) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut ok = w.write_record(["panel", "series", "x", "y"]).is_ok();
    for panel in &chart.panels {
        for s in &panel.series {
            for &(x, y) in &s.points {
                ok = ok
                    && w.write_record([
                        panel.y_label.as_str(),
                        s.label.as_str(),
                        &csv_value(x),
                        &csv_value(y),
                    ])
                    .is_ok();
            }
        }
        for &t in &panel.vlines {
            ok = ok
                && w.write_record([panel.y_label.as_str(), "vertical line", &csv_value(t), ""])
                    .is_ok();
        }
    }
    let _ = ok;
    String::from_utf8(w.into_inner().unwrap_or_default()).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_split_at_undrawable_points() {
        let pts = [
            (1.0, 1.0),
            (2.0, 0.0),
            (3.0, 2.0),
            (4.0, f64::INFINITY),
            (5.0, 3.0),
            (6.0, 4.0),
        ];
        let s = segments(&pts, false, true);
        assert_eq!(
            s,
            vec![
                vec![(1.0, 1.0)],
                vec![(3.0, 2.0)],
                vec![(5.0, 3.0), (6.0, 4.0)]
            ]
        );
        assert_eq!(segments(&pts, false, false).len(), 2);
    }

    #[test]
    fn ranges_handle_empty_constant_and_log() {
        assert_eq!(axis_range(std::iter::empty(), true), (0.1, 10.0));
        let (a, b) = axis_range([2.0, 2.0].into_iter(), false);
        assert!(a < 2.0 && b > 2.0);
        let (a, b) = axis_range([0.0, 1e-3, 1e2, f64::INFINITY].into_iter(), true);
        assert!(a < 1e-3 && a > 1e-4 && b > 1e2 && b < 1e3);
    }

    #[test]
    fn empty_and_infinite_series_render_without_error() {
        let mut panel = Panel::new("t [s]", "y [-]");
        panel.y_log = true;
        panel.series.push(Series::new("empty", vec![], 0));
        panel.series.push(Series::new(
            "inf",
            vec![(0.0, f64::INFINITY), (1.0, 0.0)],
            1,
        ));
        panel.vlines = vec![0.5, f64::NAN];
        let chart = Chart {
            title: "t".into(),
            panels: vec![panel],
        };
        let svg = svg(&chart).unwrap();
        assert!(svg.contains("<svg") && svg.contains("</svg>"));
        assert!(svg.contains("no drawable data"));
    }
}
