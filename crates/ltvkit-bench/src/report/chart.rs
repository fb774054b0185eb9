//! A small line-chart description and its rendering with plotters to SVG text and PNG files.
//!
//! Non-finite points, and non-positive points on a logarithmic axis, cannot be drawn: they split
//! the line (an isolated point becomes a marker) and never cause an error or a panic.

use std::sync::OnceLock;

use plotters::coord::combinators::{BindKeyPoints, IntoLogRange};
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::element::IntoDynElement;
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
    /// The corner with the fewest data points.
    Auto,
    UpperRight,
    UpperLeft,
    LowerRight,
    LowerLeft,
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
            legend: Legend::Auto,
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
        format!("{v:.1e}").replace(".0e", "e")
    }
}

/// Tick positions of a logarithmic axis: powers of ten (thinned to at most 8), or 1-2-5
/// multiples when the range spans less than two decades, or the ends for a very narrow range.
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let (d0, d1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let decades: Vec<f64> = (d0..=d1)
        .map(|d| 10f64.powi(d))
        .filter(|v| *v >= lo && *v <= hi)
        .collect();
    if decades.len() >= 2 {
        let stride = decades.len().div_ceil(8);
        return decades.into_iter().step_by(stride).collect();
    }
    for mantissas in [
        &[1.0, 2.0, 5.0][..],
        &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0][..],
    ] {
        let ticks: Vec<f64> = (d0..=d1)
            .flat_map(|d| mantissas.iter().map(move |m| m * 10f64.powi(d)))
            .filter(|v| *v >= lo && *v <= hi)
            .collect();
        if ticks.len() >= 2 {
            return ticks;
        }
    }
    nice_ticks(lo, hi)
}

/// Evenly spaced ticks at a 1-2-5 step giving 3 to 7 ticks inside `[lo, hi]`.
fn nice_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = hi - lo;
    if !(span.is_finite() && span > 0.0) {
        return vec![lo];
    }
    let mut step = 10f64.powf((span / 5.0).log10().floor());
    for factor in [1.0, 2.0, 5.0, 10.0] {
        if span / (step * factor) <= 6.0 {
            step *= factor;
            break;
        }
    }
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|i| i as f64 * step).collect()
}

/// Light grid lines of a logarithmic axis: 1..9 times each power of ten (decades only when the
/// range is wide).
fn log_light(lo: f64, hi: f64) -> Vec<f64> {
    let (d0, d1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let mantissas: &[f64] = if d1 - d0 > 8 {
        &[1.0]
    } else {
        &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]
    };
    (d0..=d1)
        .flat_map(|d| mantissas.iter().map(move |m| m * 10f64.powi(d)))
        .filter(|v| *v >= lo && *v <= hi)
        .collect()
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
    bitmap: bool,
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
    let logx = || {
        (x0..x1)
            .log_scale()
            .with_key_points(log_ticks(x0, x1))
            .with_light_points(log_light(x0, x1))
    };
    let logy = || {
        (y0..y1)
            .log_scale()
            .with_key_points(log_ticks(y0, y1))
            .with_light_points(log_light(y0, y1))
    };
    let y = (y0, y1);
    let legend = legend_position(panel, (x0, x1), (y0, y1));
    match (panel.x_log, panel.y_log) {
        (false, false) => draw_in(area, panel, x0..x1, y0..y1, y, legend, bitmap),
        (true, false) => draw_in(area, panel, logx(), y0..y1, y, legend, bitmap),
        (false, true) => draw_in(area, panel, x0..x1, logy(), y, legend, bitmap),
        (true, true) => draw_in(area, panel, logx(), logy(), y, legend, bitmap),
    }
}

/// Position in `[0, 1]` along an axis (log axes in log space).
fn normalized(v: f64, (lo, hi): (f64, f64), log: bool) -> f64 {
    if log {
        (v.log10() - lo.log10()) / (hi.log10() - lo.log10())
    } else {
        (v - lo) / (hi - lo)
    }
}

/// The requested legend corner, or for `Auto` the corner box (40% x 35% of the axes) holding
/// the fewest drawable points.
fn legend_position(panel: &Panel, xr: (f64, f64), yr: (f64, f64)) -> SeriesLabelPosition {
    use SeriesLabelPosition as P;
    let corners = [
        (P::UpperRight, Legend::UpperRight, (0.6, 1.0), (0.65, 1.0)),
        (P::UpperLeft, Legend::UpperLeft, (0.0, 0.4), (0.65, 1.0)),
        (P::LowerRight, Legend::LowerRight, (0.6, 1.0), (0.0, 0.35)),
        (P::LowerLeft, Legend::LowerLeft, (0.0, 0.4), (0.0, 0.35)),
    ];
    if let Some((p, ..)) = corners.iter().find(|c| c.1 == panel.legend) {
        return p.clone();
    }
    // Count the points and 7 samples along each segment between drawable neighbours, so
    // sparse lines crossing a corner count too.
    let mut counts = [0usize; 4];
    let mut count = |nx: f64, ny: f64| {
        for (count, (_, _, bx, by)) in counts.iter_mut().zip(&corners) {
            if nx >= bx.0 && nx <= bx.1 && ny >= by.0 && ny <= by.1 {
                *count += 1;
            }
        }
    };
    for s in &panel.series {
        let mut previous: Option<(f64, f64)> = None;
        for &(x, y) in &s.points {
            if !(drawable(x, panel.x_log) && drawable(y, panel.y_log)) {
                previous = None;
                continue;
            }
            let p = (
                normalized(x, xr, panel.x_log),
                normalized(y, yr, panel.y_log),
            );
            if let Some(q) = previous {
                for i in 1..8 {
                    let f = i as f64 / 8.0;
                    count(q.0 + f * (p.0 - q.0), q.1 + f * (p.1 - q.1));
                }
            }
            count(p.0, p.1);
            previous = Some(p);
        }
    }
    let best = (0..4).min_by_key(|&i| (counts[i], i)).unwrap_or(0);
    corners[best].0.clone()
}

/// The legend sample of a series: a short line, with a gap in the middle when dashed.
fn legend_line<'a, DB: DrawingBackend + 'a>(
    x: i32,
    y: i32,
    dashed: bool,
    style: ShapeStyle,
) -> impl IntoDynElement<'a, DB, (i32, i32)> {
    let gap = if dashed { 3 } else { 0 };
    EmptyElement::at((x, y))
        + PathElement::new(vec![(0, 0), (9 - gap, 0)], style)
        + PathElement::new(vec![(9 + gap, 0), (18, 0)], style)
}

fn draw_in<DB, X, Y>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    x: X,
    y: Y,
    (y0, y1): (f64, f64),
    legend: SeriesLabelPosition,
    bitmap: bool,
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
        let dashed = s.stroke == Stroke::Dashed;
        for seg in segments(&s.points, panel.x_log, panel.y_log) {
            let annotation = if seg.len() == 1 {
                chart
                    .draw_series(seg.iter().map(|&p| Circle::new(p, 3, c.filled())))
                    .map_err(err)?
            } else {
                match s.stroke {
                    // The bitmap rasterizer joins thick polylines with unbounded miters, which
                    // spike at sharp turns: draw each segment on its own there.
                    Stroke::Solid if bitmap => chart
                        .draw_series(
                            seg.windows(2)
                                .map(|w| PathElement::new(vec![w[0], w[1]], style)),
                        )
                        .map_err(err)?,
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
                    .legend(move |(x, y)| legend_line(x, y, dashed, style));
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
                .legend(move |(x, y)| legend_line(x, y, dashed, style));
            any_label = true;
        }
    }
    if any_label {
        let position = legend;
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
    bitmap: bool,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(err)?;
    let body = root.titled(&chart.title, ("sans-serif", 20)).map_err(err)?;
    if !chart.panels.is_empty() {
        let areas = body.split_evenly((chart.panels.len(), 1));
        for (area, panel) in areas.iter().zip(&chart.panels) {
            draw_panel(area, panel, bitmap)?;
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
        draw_chart(root, chart, false)?;
    }
    Ok(out)
}

/// Renders the chart as PNG bytes: drawn into an RGB buffer (`bitmap`), encoded losslessly
/// with fast compression and adaptive filters (a figure is written once and viewed, not
/// archived).
pub fn png(chart: &Chart) -> Result<Vec<u8>, String> {
    let (pixels, width, height) = bitmap(chart)?;
    encode_png(&pixels, width, height).map_err(|e| e.to_string())
}

/// The chart drawn into 8-bit RGB pixels, row after row, with its width and height.
fn bitmap(chart: &Chart) -> Result<(Vec<u8>, u32, u32), String> {
    register_font()?;
    let (width, height) = size(chart);
    let mut pixels = vec![0u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (width, height)).into_drawing_area();
        draw_chart(root, chart, true)?;
    }
    Ok((pixels, width, height))
}

/// `pixels` (8-bit RGB, row after row) as a PNG.
fn encode_png(pixels: &[u8], width: u32, height: u32) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    encoder.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(pixels)?;
    writer.finish()?;
    Ok(out)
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
    fn log_ticks_are_nice_and_inside() {
        assert_eq!(log_ticks(8.9e-6, 2.2e-4), vec![1e-5, 1e-4]);
        assert_eq!(log_ticks(1.5, 30.0), vec![2.0, 5.0, 10.0, 20.0]);
        assert_eq!(log_ticks(1e-6, 1e6).len(), 7);
        let narrow = log_ticks(0.179, 0.205);
        assert_eq!(narrow.len(), 6);
        assert!((narrow[0] - 0.18).abs() < 1e-12 && (narrow[5] - 0.205).abs() < 1e-12);
        assert_eq!(tick(&1.5e-5), "1.5e-5");
        assert_eq!(tick(&1e-6), "1e-6");
        assert_eq!(tick(&0.25), "0.25");
    }

    #[test]
    fn auto_legend_avoids_the_data() {
        // A rising ECDF-like curve leaves the upper left corner free.
        let mut panel = Panel::new("x", "y");
        panel.series.push(Series::new(
            "rising",
            (0..100)
                .map(|i| (i as f64, (i as f64 / 99.0).powi(4)))
                .collect(),
            0,
        ));
        let pos = legend_position(&panel, (0.0, 99.0), (0.0, 1.0));
        assert!(matches!(pos, SeriesLabelPosition::UpperLeft));
        // A falling curve leaves the upper right corner free.
        panel.series[0].points = (0..100)
            .map(|i| (i as f64, 1.0 - i as f64 / 99.0))
            .collect();
        let pos = legend_position(&panel, (0.0, 99.0), (0.0, 1.0));
        assert!(matches!(pos, SeriesLabelPosition::UpperRight));
        panel.legend = Legend::LowerLeft;
        assert!(matches!(
            legend_position(&panel, (0.0, 99.0), (0.0, 1.0)),
            SeriesLabelPosition::LowerLeft
        ));
    }

    #[test]
    fn ranges_handle_empty_constant_and_log() {
        assert_eq!(axis_range(std::iter::empty(), true), (0.1, 10.0));
        let (a, b) = axis_range([2.0, 2.0].into_iter(), false);
        assert!(a < 2.0 && b > 2.0);
        let (a, b) = axis_range([0.0, 1e-3, 1e2, f64::INFINITY].into_iter(), true);
        assert!(a < 1e-3 && a > 1e-4 && b > 1e2 && b < 1e3);
    }

    /// The PNG decodes (by the `png` decoder) to exactly the pixels drawn: the encoding is
    /// lossless, and the drawing is not blank.
    #[test]
    fn png_holds_the_drawn_pixels() {
        let mut panel = Panel::new("t [s]", "y [-]");
        panel.series.push(Series::new(
            "wave",
            (0..200)
                .map(|i| (i as f64, (i as f64 / 9.0).sin()))
                .collect(),
            2,
        ));
        let chart = Chart {
            title: "a wave".into(),
            panels: vec![panel],
        };
        let (pixels, width, height) = bitmap(&chart).unwrap();
        let bytes = png(&chart).unwrap();
        let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
            .read_info()
            .unwrap();
        let mut decoded = vec![0u8; reader.output_buffer_size()];
        let frame = reader.next_frame(&mut decoded).unwrap();
        assert_eq!((frame.width, frame.height), (width, height));
        assert_eq!(frame.color_type, png::ColorType::Rgb);
        assert!(
            decoded == pixels,
            "decoded pixels differ from the drawn ones"
        );
        assert!(pixels.iter().any(|&v| v != 255), "a blank figure");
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
