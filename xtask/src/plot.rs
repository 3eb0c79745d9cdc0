//! Figures as data, rendered the same way to PNG and SVG with plotters.
//!
//! Text is drawn with DejaVu Sans (the `dejavu` crate; Bitstream Vera / DejaVu licence, free to
//! embed and redistribute) through plotters' ab_glyph backend, so PNG figures render identically
//! on machines with no system fonts. SVG files keep text as `<text>` in "sans-serif" (laid out with
//! the same embedded font metrics); heat maps are embedded in them as PNG data.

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

/// A 2-D state-space panel: a background raster, zero contours, filled obstacles, lines, markers.
pub struct MapPanel {
    pub title: String,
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
    {
        let root = BitMapBackend::new(png, figure.size).into_drawing_area();
        render(&root, figure)?;
        root.present()
            .map_err(|e| anyhow!("writing {}: {e}", png.display()))?;
    }
    {
        let root = SVGBackend::new(svg, figure.size).into_drawing_area();
        render(&root, figure)?;
        root.present()
            .map_err(|e| anyhow!("writing {}: {e}", svg.display()))?;
    }
    Ok(())
}

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("plotting: {e:?}")
}

fn render<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, figure: &Figure) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let body = root
        .titled(&figure.caption, ("sans-serif", 20))
        .map_err(err)?;
    let areas: Vec<DrawingArea<DB, Shift>> = match &figure.arrangement {
        Arrangement::Row => body.split_evenly((1, figure.panels.len())),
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
            Panel::Map(m) => draw_map(area, m)?,
            Panel::Series(s) => draw_series(area, s)?,
        }
    }
    Ok(())
}

fn draw_map<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, m: &MapPanel) -> Result<()> {
    let mut chart = ChartBuilder::on(area)
        .caption(&m.title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(34)
        .y_label_area_size(40)
        .build_cartesian_2d(m.x.0..m.x.1, m.y.0..m.y.1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x1 (m)")
        .y_desc("x2 (m)")
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    if let Some(r) = &m.background {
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
    for o in &m.obstacles {
        chart
            .draw_series(std::iter::once(Polygon::new(
                o.clone(),
                RGBColor(70, 70, 70).mix(0.85).filled(),
            )))
            .map_err(err)?;
    }
    chart
        .draw_series(
            m.contour
                .iter()
                .map(|s| PathElement::new(vec![(s[0], s[1]), (s[2], s[3])], BLACK.stroke_width(2))),
        )
        .map_err(err)?;
    let mut labelled = false;
    for l in &m.lines {
        labelled |= draw_line(&mut chart, l)?;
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

fn draw_line<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    l: &Line,
) -> Result<bool> {
    let style = l.colour.stroke_width(l.width);
    let colour = l.colour;
    let width = l.width;
    let anno = if l.dashed {
        chart
            .draw_series(DashedLineSeries::new(l.points.iter().copied(), 6, 4, style))
            .map_err(err)?
    } else {
        chart
            .draw_series(LineSeries::new(l.points.iter().copied(), style))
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
    let mut labelled = false;
    for l in &s.lines {
        labelled |= draw_line(&mut chart, l)?;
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
