//! Plot helpers: the embedded font and the colour maps of the figures.
//!
//! Text is drawn with DejaVu Sans (the `dejavu` crate; Bitstream Vera / DejaVu licence, free to
//! embed and redistribute) through plotters' ab_glyph backend, so figures render identically on
//! machines with no system fonts.

use anyhow::{anyhow, Result};
use plotters::style::{FontStyle, RGBColor};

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
