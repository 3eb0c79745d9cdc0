//! Figures as data, rendered the same way to PNG and SVG with plotters.
//!
//! Text is drawn with DejaVu Sans (the `dejavu` crate; Bitstream Vera / DejaVu licence, free to
//! embed and redistribute) through plotters' ab_glyph backend, so PNG figures render identically
//! on machines with no system fonts. SVG files keep text as `<text>` in "sans-serif" (laid out with
//! the same embedded font metrics); heat maps are embedded in them as PNG data at the raster's own
//! resolution (one image pixel per grid node, smoothed by the viewer as the PNG's bilinear map).
//!
//! State-space panels are drawn to scale: one data unit spans the same number of pixels along x
//! and y (the plot box is narrowed or shortened to the data's aspect), so discs are round and
//! clearances read right. Lines are thinned to half a pixel ([`crate::thin`]); the JSON files keep
//! every number. PNG files are written at the highest deflate level with adaptive filters.

use crate::thin;
use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::element::BitMapElement;
use plotters::prelude::*;
use plotters::style::{FontStyle, RGBColor};
use plotters_svg::SVGBackend;
use reach_value::Grid;
use std::path::Path;

/// Registers the embedded font as plotters' "sans-serif".
pub fn register_fonts() -> Result<()> {
    plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
        .map_err(|_| anyhow!("embedded DejaVu Sans font could not be loaded"))
}

/// A diverging map for signed values: red for negative (unsafe), white at 0, blue for positive,
/// saturating at |value| = scale.
pub fn diverging(value: f64, scale: f64) -> RGBColor {
    if value.is_nan() {
        return RGBColor(128, 128, 128);
    }
    let t = (value / scale).clamp(-1.0, 1.0);
    let mix = |a: f64, b: f64, s: f64| (a + (b - a) * s).round() as u8;
    if t < 0.0 {
        let s = -t;
        RGBColor(
            mix(255.0, 178.0, s),
            mix(255.0, 24.0, s),
            mix(255.0, 43.0, s),
        )
    } else {
        RGBColor(
            mix(255.0, 33.0, t),
            mix(255.0, 102.0, t),
            mix(255.0, 172.0, t),
        )
    }
}

/// The line colours of the figures (colour-blind safe, Okabe-Ito).
pub const PALETTE: [RGBColor; 6] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
];

/// Values on a uniform grid, row-major (index j * nx + i, as `reach_value::Landscape`), with
/// the scale of the colour map.
#[derive(Clone)]
pub struct Raster {
    pub grid: Grid,
    pub values: Vec<f64>,
    /// Colour scale: |value| at which the diverging map saturates.
    pub scale: f64,
}

impl Raster {
    /// Bilinear interpolation of the grid at (x, y) (clamped to the grid).
    fn at(&self, x: f64, y: f64) -> f64 {
        let g = &self.grid;
        let fx =
            ((x - g.x_min) / (g.x_max - g.x_min) * (g.nx - 1) as f64).clamp(0.0, (g.nx - 1) as f64);
        let fy =
            ((y - g.y_min) / (g.y_max - g.y_min) * (g.ny - 1) as f64).clamp(0.0, (g.ny - 1) as f64);
        let (i, j) = ((fx as usize).min(g.nx - 2), (fy as usize).min(g.ny - 2));
        let (tx, ty) = (fx - i as f64, fy - j as f64);
        let v = |i: usize, j: usize| self.values[j * g.nx + i];
        (1.0 - ty) * ((1.0 - tx) * v(i, j) + tx * v(i + 1, j))
            + ty * ((1.0 - tx) * v(i, j + 1) + tx * v(i + 1, j + 1))
    }
}

/// A polyline in data coordinates.
pub struct Line {
    pub points: Vec<(f64, f64)>,
    pub colour: RGBColor,
    pub width: u32,
    pub dashed: bool,
    /// Legend entry (series panels and maps).
    pub label: Option<String>,
}

/// Marker shapes.
#[derive(Clone, Copy)]
pub enum MarkerKind {
    Dot,
    Triangle,
    Cross,
    /// The goal: a gold disc with a black rim.
    Goal,
}

/// A marker in data coordinates.
pub struct Marker {
    pub at: (f64, f64),
    pub kind: MarkerKind,
    pub colour: RGBColor,
    pub size: i32,
}

/// The axis descriptions of the 2-D state-space panels.
pub const STATE_AXES: [&str; 2] = ["x1 (m)", "x2 (m)"];

/// A 2-D state-space panel: a background raster, zero contours, filled obstacles, lines, markers.
pub struct MapPanel {
    pub title: String,
    /// The axis descriptions, x then y ([`STATE_AXES`] for the 2-D state-space figures).
    pub axes: [&'static str; 2],
    pub x: (f64, f64),
    pub y: (f64, f64),
    pub background: Option<Raster>,
    /// Segments [x1, y1, x2, y2] drawn in black (the {V = 0} or {h = 0} contour).
    pub contour: Vec<[f64; 4]>,
    /// Filled polygons (obstacles).
    pub obstacles: Vec<Vec<(f64, f64)>>,
    pub lines: Vec<Line>,
    pub markers: Vec<Marker>,
}

/// A time-series panel.
pub struct SeriesPanel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x: (f64, f64),
    pub y: (f64, f64),
    pub lines: Vec<Line>,
}

/// One panel of a figure.
pub enum Panel {
    Map(MapPanel),
    Series(SeriesPanel),
}

/// How the panels are laid out.
pub enum Arrangement {
    /// Side by side, equal widths.
    Row,
    /// Stacked, with relative heights.
    Column(Vec<u32>),
    /// Rows of `columns` equal panels, filled row by row.
    Grid { columns: usize },
}

/// A figure: size in pixels, caption, panels.
pub struct Figure {
    pub size: (u32, u32),
    pub caption: String,
    pub panels: Vec<Panel>,
    pub arrangement: Arrangement,
}

/// Renders the figure to a PNG file at `png` and an SVG file at `svg`.
pub fn save(figure: &Figure, png: &Path, svg: &Path) -> Result<()> {
    let (w, h) = figure.size;
    let mut pixels = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, figure.size).into_drawing_area();
        render(&root, figure, &mut Heat::Pixels)?;
        root.present().map_err(err)?;
    }
    std::fs::write(png, png_bytes(w, h, &pixels)?)
        .map_err(|e| anyhow!("writing {}: {e}", png.display()))?;
    let mut text = String::new();
    let mut rasters = Vec::new();
    {
        let root = SVGBackend::with_string(&mut text, figure.size).into_drawing_area();
        render(&root, figure, &mut Heat::Placeholders(&mut rasters))?;
        root.present().map_err(err)?;
    }
    let text = embed_rasters(text, &rasters)?;
    std::fs::write(svg, text).map_err(|e| anyhow!("writing {}: {e}", svg.display()))
}

/// An RGB image (8 bits per channel, rows top to bottom) as PNG bytes, at the best deflate level
/// with adaptive filters.
pub fn png_bytes(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut out, width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_compression(png::Compression::Best);
        encoder.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
        let mut writer = encoder
            .write_header()
            .map_err(|e| anyhow!("encoding PNG: {e}"))?;
        writer
            .write_image_data(rgb)
            .map_err(|e| anyhow!("encoding PNG: {e}"))?;
    }
    Ok(out)
}

/// How heat maps are drawn: as pixels (PNG), or as placeholder rectangles replaced afterwards by
/// images at the raster's resolution (SVG; [`embed_rasters`]), the rasters collected in order.
enum Heat<'a> {
    Pixels,
    Placeholders(&'a mut Vec<PlacedRaster>),
}

/// A heat map and the data ranges of the panel it fills.
struct PlacedRaster {
    raster: Raster,
    x: (f64, f64),
    y: (f64, f64),
}

/// The fill colour of the k-th placeholder (no figure draws in these colours).
fn placeholder_colour(k: usize) -> RGBColor {
    RGBColor(1, 2, k as u8)
}

/// Standard base64 with padding.
fn base64(bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ALPHABET[(n >> (18 - 6 * k)) as usize & 63] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// The value of attribute `name` in an SVG tag.
fn attribute(tag: &str, name: &str) -> Option<f64> {
    let start = tag.find(&format!(" {name}=\""))? + name.len() + 3;
    let end = start + tag[start..].find('"')?;
    tag[start..end].parse().ok()
}

/// Replaces the k-th placeholder rectangle of `svg` by raster k as an embedded PNG with one pixel
/// per grid node: the image spans the grid's range plus half a cell on every side, so that each
/// node sits at a pixel centre, and is clipped to the plot box.
fn embed_rasters(mut svg: String, rasters: &[PlacedRaster]) -> Result<String> {
    for (k, PlacedRaster { raster, x, y }) in rasters.iter().enumerate() {
        let c = placeholder_colour(k);
        let fill = format!("fill=\"#{:02X}{:02X}{:02X}\"", c.0, c.1, c.2);
        let at = svg
            .find(&fill)
            .ok_or_else(|| anyhow!("heat map {k}: placeholder missing from the SVG"))?;
        let start = svg[..at]
            .rfind("<rect")
            .ok_or_else(|| anyhow!("heat map {k}: placeholder is not a rectangle"))?;
        let end = at
            + svg[at..]
                .find("/>")
                .ok_or_else(|| anyhow!("heat map {k}: unterminated placeholder"))?
            + 2;
        let tag = &svg[start..end];
        let box_of = |name| attribute(tag, name).ok_or_else(|| anyhow!("heat map {k}: no {name}"));
        let (bx, by, bw, bh) = (
            box_of("x")?,
            box_of("y")?,
            box_of("width")?,
            box_of("height")?,
        );
        let g = &raster.grid;
        let mut rgb = Vec::with_capacity(g.nx * g.ny * 3);
        for j in (0..g.ny).rev() {
            for i in 0..g.nx {
                let c = diverging(raster.values[j * g.nx + i], raster.scale);
                rgb.extend_from_slice(&[c.0, c.1, c.2]);
            }
        }
        let png = png_bytes(g.nx as u32, g.ny as u32, &rgb)?;
        // Pixels per data unit, and the image's box in pixels.
        let (sx, sy) = (bw / (x.1 - x.0), bh / (y.1 - y.0));
        let (cx, cy) = (
            (g.x_max - g.x_min) / (g.nx - 1) as f64,
            (g.y_max - g.y_min) / (g.ny - 1) as f64,
        );
        let left = bx + (g.x_min - 0.5 * cx - x.0) * sx;
        let top = by + (y.1 - (g.y_max + 0.5 * cy)) * sy;
        let width = (g.x_max - g.x_min + cx) * sx;
        let height = (g.y_max - g.y_min + cy) * sy;
        let element = format!(
            "<clipPath id=\"heat{k}\"><rect x=\"{bx}\" y=\"{by}\" width=\"{bw}\" height=\"{bh}\"/></clipPath>\n\
             <image clip-path=\"url(#heat{k})\" x=\"{left:.2}\" y=\"{top:.2}\" width=\"{width:.2}\" height=\"{height:.2}\" preserveAspectRatio=\"none\" href=\"data:image/png;base64,{}\"/>",
            base64(&png)
        );
        svg.replace_range(start..end, &element);
    }
    Ok(svg)
}

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("plotting: {e:?}")
}

fn render<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    figure: &Figure,
    heat: &mut Heat<'_>,
) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let body = root
        .titled(&figure.caption, ("sans-serif", 20))
        .map_err(err)?;
    let areas: Vec<DrawingArea<DB, Shift>> = match &figure.arrangement {
        Arrangement::Row => body.split_evenly((1, figure.panels.len())),
        Arrangement::Grid { columns } => {
            let columns = (*columns).max(1);
            body.split_evenly((figure.panels.len().div_ceil(columns), columns))
        }
        Arrangement::Column(weights) => {
            let total: u32 = weights.iter().sum();
            let height = body.dim_in_pixel().1;
            let mut rest = body;
            let mut out = Vec::new();
            for w in &weights[..weights.len() - 1] {
                let (top, bottom) = rest.split_vertically(height * w / total);
                out.push(top);
                rest = bottom;
            }
            out.push(rest);
            out
        }
    };
    for (area, panel) in areas.iter().zip(&figure.panels) {
        match panel {
            Panel::Map(m) => draw_map(area, m, heat)?,
            Panel::Series(s) => draw_series(area, s)?,
        }
    }
    Ok(())
}

/// Margin around a panel, and the sizes of its label areas (pixels).
const MARGIN: u32 = 8;
const X_LABELS: u32 = 34;
const Y_LABELS: u32 = 40;

/// The extra (left, right, top, bottom) margins that give a plot box of at most `plot` pixels
/// the aspect of the data ranges `dx` by `dy`, centred: one data unit spans the same number of
/// pixels along both axes (to a pixel).
pub fn to_scale(plot: (u32, u32), dx: f64, dy: f64) -> (u32, u32, u32, u32) {
    let (w, h) = (f64::from(plot.0), f64::from(plot.1));
    let scale = (w / dx).min(h / dy);
    let (fit_w, fit_h) = ((dx * scale).round(), (dy * scale).round());
    let extra_w = (w - fit_w).max(0.0) as u32;
    let extra_h = (h - fit_h).max(0.0) as u32;
    (
        extra_w / 2,
        extra_w - extra_w / 2,
        extra_h / 2,
        extra_h - extra_h / 2,
    )
}

/// Pixels per data unit along x and y of a chart's plot box.
fn pixel_scale<DB: DrawingBackend>(
    chart: &Chart<'_, DB>,
    x: (f64, f64),
    y: (f64, f64),
) -> (f64, f64) {
    let (w, h) = chart.plotting_area().dim_in_pixel();
    (f64::from(w) / (x.1 - x.0), f64::from(h) / (y.1 - y.0))
}

fn draw_map<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    m: &MapPanel,
    heat: &mut Heat<'_>,
) -> Result<()> {
    // The caption as ChartBuilder draws it (inside the margin), then the plot box to scale.
    let titled = area
        .margin(MARGIN, MARGIN, MARGIN, MARGIN)
        .titled(&m.title, ("sans-serif", 16))
        .map_err(err)?;
    let (w, h) = titled.dim_in_pixel();
    let (left, right, top, bottom) = to_scale(
        (w.saturating_sub(Y_LABELS), h.saturating_sub(X_LABELS)),
        m.x.1 - m.x.0,
        m.y.1 - m.y.0,
    );
    let mut chart = ChartBuilder::on(&titled)
        .margin_left(left)
        .margin_right(right)
        .margin_top(top)
        .margin_bottom(bottom)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(m.x.0..m.x.1, m.y.0..m.y.1)
        .map_err(err)?;
    let scale = pixel_scale(&chart, m.x, m.y);
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(m.axes[0])
        .y_desc(m.axes[1])
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    match (&m.background, heat) {
        (Some(r), Heat::Placeholders(rasters)) => {
            let k = rasters.len();
            rasters.push(PlacedRaster {
                raster: r.clone(),
                x: m.x,
                y: m.y,
            });
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(m.x.0, m.y.1), (m.x.1, m.y.0)],
                    placeholder_colour(k).filled(),
                )))
                .map_err(err)?;
        }
        (Some(r), Heat::Pixels) => {
            let (w, h) = chart.plotting_area().dim_in_pixel();
            let mut buf = Vec::with_capacity((w * h * 3) as usize);
            for py in 0..h {
                for px in 0..w {
                    let x = m.x.0 + (px as f64 + 0.5) / w as f64 * (m.x.1 - m.x.0);
                    let y = m.y.1 - (py as f64 + 0.5) / h as f64 * (m.y.1 - m.y.0);
                    let c = diverging(r.at(x, y), r.scale);
                    buf.extend_from_slice(&[c.0, c.1, c.2]);
                }
            }
            let image = BitMapElement::with_owned_buffer((m.x.0, m.y.1), (w, h), buf)
                .ok_or_else(|| anyhow!("heat map buffer too small"))?;
            chart.draw_series(std::iter::once(image)).map_err(err)?;
        }
        (None, _) => {}
    }
    for o in &m.obstacles {
        chart
            .draw_series(std::iter::once(Polygon::new(
                o.clone(),
                RGBColor(70, 70, 70).mix(0.85).filled(),
            )))
            .map_err(err)?;
    }
    // Contour segments chained into polylines (ends matched to a thousandth of a pixel), thinned.
    let contour = thin::chain(&m.contour, (1e-3 / scale.0, 1e-3 / scale.1));
    chart
        .draw_series(contour.iter().map(|line| {
            PathElement::new(
                thin::thin(line, scale, thin::TOLERANCE_PX),
                BLACK.stroke_width(2),
            )
        }))
        .map_err(err)?;
    let mut labelled = false;
    for l in &m.lines {
        labelled |= draw_line(&mut chart, l, scale)?;
    }
    for mk in &m.markers {
        let style = mk.colour.stroke_width(2);
        let (x, y) = mk.at;
        match mk.kind {
            MarkerKind::Dot => chart
                .draw_series(std::iter::once(Circle::new(
                    (x, y),
                    mk.size,
                    mk.colour.filled(),
                )))
                .map(|_| ()),
            MarkerKind::Cross => chart
                .draw_series(std::iter::once(Cross::new((x, y), mk.size, style)))
                .map(|_| ()),
            MarkerKind::Triangle => chart
                .draw_series(std::iter::once(TriangleMarker::new(
                    (x, y),
                    mk.size,
                    mk.colour.filled(),
                )))
                .map(|_| ()),
            MarkerKind::Goal => {
                chart
                    .draw_series(std::iter::once(Circle::new(
                        (x, y),
                        mk.size,
                        RGBColor(230, 159, 0).filled(),
                    )))
                    .map_err(err)?;
                chart
                    .draw_series(std::iter::once(Circle::new(
                        (x, y),
                        mk.size,
                        BLACK.stroke_width(2),
                    )))
                    .map(|_| ())
            }
        }
        .map_err(err)?;
    }
    if labelled {
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    }
    Ok(())
}

type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    position: SeriesLabelPosition,
) -> Result<()> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .draw()
        .map_err(err)
}

/// Draws `l` thinned to half a pixel at `scale` (pixels per data unit along x and y).
fn draw_line<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    l: &Line,
    scale: (f64, f64),
) -> Result<bool> {
    let style = l.colour.stroke_width(l.width);
    let colour = l.colour;
    let width = l.width;
    let points = thin::thin(&l.points, scale, thin::TOLERANCE_PX);
    let anno = if l.dashed {
        chart
            .draw_series(DashedLineSeries::new(points, 6, 4, style))
            .map_err(err)?
    } else {
        chart
            .draw_series(LineSeries::new(points, style))
            .map_err(err)?
    };
    if let Some(label) = &l.label {
        anno.label(label.as_str()).legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(width))
        });
        return Ok(true);
    }
    Ok(false)
}

fn draw_series<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, s: &SeriesPanel) -> Result<()> {
    let mut chart = ChartBuilder::on(area)
        .caption(&s.title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(34)
        .y_label_area_size(48)
        .build_cartesian_2d(s.x.0..s.x.1, s.y.0..s.y.1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(s.x_label.as_str())
        .y_desc(s.y_label.as_str())
        .label_style(("sans-serif", 13))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    let scale = pixel_scale(&chart, s.x, s.y);
    let mut labelled = false;
    for l in &s.lines {
        labelled |= draw_line(&mut chart, l, scale)?;
    }
    if labelled {
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    Ok(())
}

/// The boundary of a circle as a closed polygon.
pub fn circle(centre: (f64, f64), radius: f64) -> Vec<(f64, f64)> {
    (0..=180)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 180.0;
            (centre.0 + radius * a.cos(), centre.1 + radius * a.sin())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// The plot box left by `to_scale` has the data's aspect to a pixel, centred.
    #[test]
    fn to_scale_gives_equal_units_on_both_axes() {
        for (plot, dx, dy) in [
            ((664, 648), 6.0, 6.0),
            ((604, 800), 0.0471, 0.0645),
            ((464, 400), 7.5, 5.5),
            ((300, 900), 1.0, 0.01),
        ] {
            let (l, r, t, b) = to_scale(plot, dx, dy);
            let (w, h) = (f64::from(plot.0 - l - r), f64::from(plot.1 - t - b));
            // One pixel of rounding on the shorter side.
            assert!(
                (w / dx - h / dy).abs() <= (1.0 / dx).max(1.0 / dy),
                "{plot:?}: {w} x {h}"
            );
            assert!(l.abs_diff(r) <= 1 && t.abs_diff(b) <= 1);
            assert!(l + r == 0 || t + b == 0);
        }
    }

    /// A disc on a wide map is drawn round in the SVG (its polygon's box is square to 2 px), and
    /// the heat map placeholder is replaced by one embedded image at the raster's resolution.
    #[test]
    fn a_disc_is_round_and_the_heat_map_is_embedded() {
        register_fonts().unwrap();
        let grid = Grid {
            x_min: 0.0,
            x_max: 4.0,
            y_min: 0.0,
            y_max: 1.0,
            nx: 9,
            ny: 3,
        };
        let values = (0..27).map(|k| k as f64 - 13.0).collect();
        let figure = Figure {
            size: (500, 500),
            caption: "test".into(),
            panels: vec![Panel::Map(MapPanel {
                axes: crate::plot::STATE_AXES,
                title: "wide".into(),
                x: (0.0, 4.0),
                y: (0.0, 1.0),
                background: Some(Raster {
                    grid,
                    values,
                    scale: 13.0,
                }),
                contour: vec![],
                obstacles: vec![circle((2.0, 0.5), 0.4)],
                lines: vec![],
                markers: vec![],
            })],
            arrangement: Arrangement::Row,
        };
        let mut text = String::new();
        let mut rasters = Vec::new();
        {
            let root = SVGBackend::with_string(&mut text, figure.size).into_drawing_area();
            render(&root, &figure, &mut Heat::Placeholders(&mut rasters)).unwrap();
            root.present().unwrap();
        }
        let svg = embed_rasters(text, &rasters).unwrap();
        assert_eq!(svg.matches("<image").count(), 1);
        assert!(!svg.contains("#010200"));
        let start = svg.find("<polygon").unwrap();
        let tag = &svg[start..start + svg[start..].find("/>").unwrap()];
        let points = &tag[tag.find("points=\"").unwrap() + 8..];
        let points = &points[..points.find('"').unwrap()];
        let (mut lo, mut hi) = ((f64::MAX, f64::MAX), (f64::MIN, f64::MIN));
        for p in points.split_whitespace() {
            let (x, y) = p.split_once(',').unwrap();
            let (x, y): (f64, f64) = (x.parse().unwrap(), y.parse().unwrap());
            lo = (lo.0.min(x), lo.1.min(y));
            hi = (hi.0.max(x), hi.1.max(y));
        }
        let (w, h) = (hi.0 - lo.0, hi.1 - lo.1);
        assert!(w > 20.0 && (w - h).abs() <= 2.0, "disc drawn {w} x {h} px");
        // The embedded PNG decodes to one pixel per node.
        let data = &svg[svg.find("base64,").unwrap() + 7..];
        let data = &data[..data.find('"').unwrap()];
        let bytes = decode_base64(data);
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let reader = decoder.read_info().unwrap();
        assert_eq!((reader.info().width, reader.info().height), (9, 3));
    }

    fn decode_base64(text: &str) -> Vec<u8> {
        const ALPHABET: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
        let mut bits = 0u32;
        let mut count = 0;
        let mut out = Vec::new();
        for c in text.bytes().filter(|c| *c != b'=') {
            bits = (bits << 6) | ALPHABET.iter().position(|a| *a == c).unwrap() as u32;
            count += 6;
            if count >= 8 {
                count -= 8;
                out.push((bits >> count) as u8);
            }
        }
        out
    }

    #[test]
    fn base64_matches_known_vectors() {
        for (input, expected) in [
            (&b""[..], ""),
            (b"f", "Zg=="),
            (b"fo", "Zm8="),
            (b"foo", "Zm9v"),
            (b"foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(input), expected);
            assert_eq!(decode_base64(expected), input);
        }
    }
}
