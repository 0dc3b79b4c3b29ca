//! Figures (plotters, PNG). Text is drawn with DejaVu Sans embedded in the
//! binary, so the figures need no system fonts.

use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::Path;
use std::sync::Once;

const FONT: &str = "sans-serif";

fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded font is valid; a failure here would be a build error in dejavu.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
        let _ = plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans::bold());
    });
}

/// Colours for successive series (colour-blind-safe Okabe–Ito set).
pub const PALETTE: [RGBColor; 7] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 0, 0),
];

/// One curve of a line chart.
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    /// Stroke width in pixels.
    pub width: u32,
    /// Draw as dots instead of a line.
    pub dots: bool,
}

impl Series {
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>, color: RGBColor) -> Self {
        Self {
            label: label.into(),
            points,
            color,
            width: 2,
            dots: false,
        }
    }
    #[allow(dead_code)] // scatter plots of the later chapters
    pub fn dots(label: impl Into<String>, points: Vec<(f64, f64)>, color: RGBColor) -> Self {
        Self {
            label: label.into(),
            points,
            color,
            width: 1,
            dots: true,
        }
    }
    pub fn width(mut self, w: u32) -> Self {
        self.width = w;
        self
    }
}

/// Axis labels and title of a chart.
pub struct Axes<'a> {
    pub title: &'a str,
    pub x: &'a str,
    pub y: &'a str,
}

fn bounds(series: &[Series]) -> ((f64, f64), (f64, f64)) {
    let mut x = (f64::INFINITY, f64::NEG_INFINITY);
    let mut y = (f64::INFINITY, f64::NEG_INFINITY);
    for (px, py) in series.iter().flat_map(|s| s.points.iter()) {
        if px.is_finite() && py.is_finite() {
            x = (x.0.min(*px), x.1.max(*px));
            y = (y.0.min(*py), y.1.max(*py));
        }
    }
    let pad = |(lo, hi): (f64, f64), frac: f64| {
        if !lo.is_finite() {
            return (-1.0, 1.0);
        }
        let span = if hi > lo {
            hi - lo
        } else {
            lo.abs().max(1e-12)
        };
        (lo - frac * span, hi + frac * span)
    };
    (pad(x, 0.0), pad(y, 0.06))
}

/// A line chart with a legend, written to `path` (PNG).
pub fn line_chart(path: &Path, axes: &Axes, series: &[Series]) -> Result<()> {
    let root = new_png(path, (1000, 650))?;
    draw_lines(&root, axes, series)?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))
}

/// Several line charts stacked vertically in one PNG.
pub fn stacked_line_charts(path: &Path, panels: &[(Axes, Vec<Series>)]) -> Result<()> {
    let root = new_png(path, (1000, 380 * panels.len() as u32))?;
    for (area, (axes, series)) in root.split_evenly((panels.len(), 1)).iter().zip(panels) {
        draw_lines(area, axes, series)?;
    }
    root.present()
        .with_context(|| format!("writing {}", path.display()))
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

fn new_png(path: &Path, size: (u32, u32)) -> Result<Area<'_>> {
    register_fonts();
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    Ok(root)
}

fn draw_lines(area: &Area, axes: &Axes, series: &[Series]) -> Result<()> {
    let ((x0, x1), (y0, y1)) = bounds(series);
    let mut chart = ChartBuilder::on(area)
        .caption(axes.title, (FONT, 22))
        .margin(12)
        .x_label_area_size(50)
        .y_label_area_size(85)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc(axes.x)
        .y_desc(axes.y)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .y_label_formatter(&|v| format_tick(*v))
        .x_label_formatter(&|v| format_tick(*v))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    let mut any_label = false;
    for s in series {
        let color = s.color;
        let style = ShapeStyle::from(color).stroke_width(s.width);
        let drawn = if s.dots {
            chart
                .draw_series(
                    s.points
                        .iter()
                        .map(|p| Circle::new(*p, s.width + 1, color.filled())),
                )
                .map_err(|e| anyhow!("{e}"))?
        } else {
            chart
                .draw_series(LineSeries::new(s.points.iter().copied(), style))
                .map_err(|e| anyhow!("{e}"))?
        };
        if !s.label.is_empty() {
            any_label = true;
            drawn.label(s.label.clone()).legend(move |(x, y)| {
                PathElement::new(
                    vec![(x, y), (x + 20, y)],
                    ShapeStyle::from(color).stroke_width(3),
                )
            });
        }
    }
    if any_label {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 15))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
    }
    Ok(())
}

/// Tick labels: plain for ordinary magnitudes, scientific for tiny or huge
/// ones, and a clean "0" for rounding residue at the origin.
pub fn format_tick(v: f64) -> String {
    let a = v.abs();
    if a < 1e-14 {
        "0".into()
    } else if !(1e-3..1e4).contains(&a) {
        format!("{v:.1e}")
    } else {
        let s = format!("{v:.4}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// One heat-map panel: `values[iy * nx + ix]`.
pub struct HeatPanel<'a> {
    pub title: String,
    pub values: &'a [f64],
}

/// Heat maps side by side over a shared grid, each with its own symmetric
/// diverging colour scale (blue < 0 < red) and colour bar.
pub fn heat_maps(
    path: &Path,
    title: &str,
    (x_label, x): (&str, &[f64]),
    (y_label, y): (&str, &[f64]),
    unit: &str,
    panels: &[HeatPanel],
) -> Result<()> {
    let root = new_png(path, (560 * panels.len() as u32, 560))?;
    let (head, body) = root.split_vertically(44);
    head.titled(title, (FONT, 24)).map_err(|e| anyhow!("{e}"))?;
    let (nx, ny) = (x.len(), y.len());
    let half = |v: &[f64]| {
        if v.len() > 1 {
            0.5 * (v[1] - v[0])
        } else {
            0.5
        }
    };
    let (hx, hy) = (half(x), half(y));
    for (area, panel) in body.split_evenly((1, panels.len())).iter().zip(panels) {
        let (map_area, bar_area) = area.split_horizontally(area.dim_in_pixel().0 - 110);
        let vmax = panel
            .values
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()))
            .max(1e-300);
        let mut chart = ChartBuilder::on(&map_area)
            .caption(&panel.title, (FONT, 18))
            .margin(8)
            .x_label_area_size(45)
            .y_label_area_size(55)
            .build_cartesian_2d((x[0] - hx)..(x[nx - 1] + hx), (y[0] - hy)..(y[ny - 1] + hy))
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 15))
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .draw_series((0..ny).flat_map(|iy| {
                (0..nx).map(move |ix| {
                    let v = panel.values[iy * nx + ix];
                    Rectangle::new(
                        [(x[ix] - hx, y[iy] - hy), (x[ix] + hx, y[iy] + hy)],
                        diverging(v / vmax).filled(),
                    )
                })
            }))
            .map_err(|e| anyhow!("{e}"))?;
        let mut bar = ChartBuilder::on(&bar_area)
            .margin_top(36)
            .margin_bottom(53)
            .margin_right(8)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..1.0, -vmax..vmax)
            .map_err(|e| anyhow!("{e}"))?;
        bar.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc(unit)
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 14))
            .y_label_formatter(&|v| format_tick(*v))
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        let steps = 100;
        bar.draw_series((0..steps).map(|i| {
            let lo = -vmax + 2.0 * vmax * i as f64 / steps as f64;
            let hi = lo + 2.0 * vmax / steps as f64;
            Rectangle::new(
                [(0.0, lo), (1.0, hi)],
                diverging(0.5 * (lo + hi) / vmax).filled(),
            )
        }))
        .map_err(|e| anyhow!("{e}"))?;
    }
    root.present()
        .with_context(|| format!("writing {}", path.display()))
}

/// Blue (−1) – white (0) – red (+1).
fn diverging(u: f64) -> RGBColor {
    let u = u.clamp(-1.0, 1.0);
    let lerp = |a: f64, b: f64, t: f64| (a + (b - a) * t).round() as u8;
    let (r, g, b) = if u < 0.0 {
        (33.0, 102.0, 172.0)
    } else {
        (178.0, 24.0, 43.0)
    };
    let t = u.abs();
    RGBColor(lerp(247.0, r, t), lerp(247.0, g, t), lerp(247.0, b, t))
}

// ---- Chapter 5 figures (flight, campaign) ----

/// One filled circle in data coordinates (a cylinder seen from above).
pub struct Disc {
    pub x: f64,
    pub y: f64,
    pub r: f64,
}

/// A map view (Fig. 5-3): `x` horizontal, `y` vertical, equal scales, over
/// `[0, x_max] × [0, y_max]`, with grey discs, paths and labelled markers.
pub fn top_view(
    path: &Path,
    axes: &Axes,
    (x_max, y_max): (f64, f64),
    discs: &[Disc],
    paths: &[Series],
    markers: &[(&str, (f64, f64), RGBColor)],
) -> Result<()> {
    let scale = 52.0;
    let w = (x_max * scale) as u32 + 150;
    let h = (y_max * scale) as u32 + 110;
    let root = new_png(path, (w, h))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(axes.title, (FONT, 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..x_max, 0.0..y_max)
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc(axes.x)
        .y_desc(axes.y)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .draw_series(discs.iter().map(|d| {
            let pts: Vec<(f64, f64)> = (0..48)
                .map(|k| {
                    let a = std::f64::consts::TAU * k as f64 / 48.0;
                    (d.x + d.r * a.cos(), d.y + d.r * a.sin())
                })
                .collect();
            Polygon::new(pts, RGBColor(150, 150, 150).filled())
        }))
        .map_err(|e| anyhow!("{e}"))?;
    for s in paths {
        let style = ShapeStyle::from(s.color).stroke_width(s.width);
        let drawn = chart
            .draw_series(LineSeries::new(s.points.iter().copied(), style))
            .map_err(|e| anyhow!("{e}"))?;
        if !s.label.is_empty() {
            let color = s.color;
            drawn.label(s.label.clone()).legend(move |(x, y)| {
                PathElement::new(
                    vec![(x, y), (x + 20, y)],
                    ShapeStyle::from(color).stroke_width(3),
                )
            });
        }
    }
    for (label, p, color) in markers {
        let color = *color;
        chart
            .draw_series(std::iter::once(Circle::new(*p, 7, color.filled())))
            .map_err(|e| anyhow!("{e}"))?
            .label(label.to_string())
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, color.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 14))
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))
}

/// Overlaid step histograms of several samples over a shared set of `bins`
/// equal bins (counts on the y axis); non-finite values are skipped.
pub fn histograms(
    path: &Path,
    axes: &Axes,
    groups: &[(String, Vec<f64>, RGBColor)],
    bins: usize,
) -> Result<()> {
    let vals = || {
        groups
            .iter()
            .flat_map(|g| g.1.iter().copied())
            .filter(|v| v.is_finite())
    };
    let lo = vals().fold(f64::INFINITY, f64::min);
    let hi = vals().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if lo.is_finite() && hi > lo {
        (lo, hi)
    } else if lo.is_finite() {
        (lo - 0.5, lo + 0.5)
    } else {
        (0.0, 1.0)
    };
    let bins = bins.max(1);
    let width = (hi - lo) / bins as f64;
    let series: Vec<Series> = groups
        .iter()
        .map(|(label, v, color)| {
            let mut counts = vec![0usize; bins];
            for x in v.iter().filter(|x| x.is_finite()) {
                let i = (((x - lo) / width) as usize).min(bins - 1);
                counts[i] += 1;
            }
            let mut pts = vec![(lo, 0.0)];
            for (i, c) in counts.iter().enumerate() {
                let x0 = lo + i as f64 * width;
                pts.push((x0, *c as f64));
                pts.push((x0 + width, *c as f64));
            }
            pts.push((hi, 0.0));
            Series::line(
                format!(
                    "{label} (n = {})",
                    v.iter().filter(|x| x.is_finite()).count()
                ),
                pts,
                *color,
            )
        })
        .collect();
    line_chart(path, axes, &series)
}
