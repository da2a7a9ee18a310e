//! # pinch-viz
//!
//! The figures pinch writes (the fingertip contact workspace, confusion matrices), drawn with
//! plotters into an in-memory bitmap, encoded as PNG and written atomically. DejaVu Sans is
//! embedded (`assets/fonts/`, Bitstream Vera licence) so that figures render identically on a
//! machine without fonts.

use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;
use thiserror::Error;

pub mod confusion;

const FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

#[derive(Debug, Error)]
pub enum VizError {
    #[error("drawing the figure failed: {0}")]
    Draw(String),
    #[error("cannot write {path}: {source}")]
    Write { path: String, source: std::io::Error },
    #[error("nothing to plot: {0}")]
    Empty(&'static str),
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded font is a valid TTF (checked by the tests), so registration cannot fail.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

fn draw_error<E: std::fmt::Debug>(e: E) -> VizError {
    VizError::Draw(format!("{e:?}"))
}

/// A scatter plot whose points carry a value shown as colour.
#[derive(Debug, Clone, PartialEq)]
pub struct ColouredScatter {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub colour_label: String,
    /// (x, y, value) triples.
    pub points: Vec<(f64, f64, f64)>,
    /// Width and height, pixels.
    pub size_px: (u32, u32),
}

/// Viridis-like map of t ∈ [0, 1] (piecewise linear through five viridis anchors).
pub fn colour_map(t: f64) -> RGBColor {
    const ANCHORS: [(f64, f64, f64); 5] =
        [(68.0, 1.0, 84.0), (59.0, 82.0, 139.0), (33.0, 145.0, 140.0), (94.0, 201.0, 98.0), (253.0, 231.0, 37.0)];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 } * (ANCHORS.len() - 1) as f64;
    let i = (t.floor() as usize).min(ANCHORS.len() - 2);
    let f = t - i as f64;
    let (a, b) = (ANCHORS[i], ANCHORS[i + 1]);
    let mix = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

fn range_of(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if hi - lo < 1e-12 {
        (lo - 0.5, hi + 0.5)
    } else {
        let pad = 0.05 * (hi - lo);
        (lo - pad, hi + pad)
    }
}

impl ColouredScatter {
    /// Renders the figure as PNG bytes.
    pub fn to_png(&self) -> Result<Vec<u8>, VizError> {
        if self.points.is_empty() {
            return Err(VizError::Empty("the scatter plot has no points"));
        }
        register_font();
        let (w, h) = self.size_px;
        let mut buffer = vec![255u8; w as usize * h as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
            root.fill(&WHITE).map_err(draw_error)?;
            let (plot_area, bar_area) = root.split_horizontally(w.saturating_sub(110));
            let (x_range, y_range) =
                (range_of(self.points.iter().map(|p| p.0)), range_of(self.points.iter().map(|p| p.1)));
            let (v_lo, v_hi) = range_of(self.points.iter().map(|p| p.2));
            let mut chart = ChartBuilder::on(&plot_area)
                .caption(&self.title, ("sans-serif", 22))
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(60)
                .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)
                .map_err(draw_error)?;
            chart
                .configure_mesh()
                .x_desc(&self.x_label)
                .y_desc(&self.y_label)
                .label_style(("sans-serif", 14))
                .draw()
                .map_err(draw_error)?;
            chart
                .draw_series(
                    self.points
                        .iter()
                        .map(|&(x, y, v)| Circle::new((x, y), 2, colour_map((v - v_lo) / (v_hi - v_lo)).filled())),
                )
                .map_err(draw_error)?;
            draw_colour_bar(&bar_area, &self.colour_label, v_lo, v_hi)?;
            root.present().map_err(draw_error)?;
        }
        encode_png(buffer, w, h)
    }

    /// Renders and writes the figure atomically.
    pub fn write_png(&self, path: &Path) -> Result<(), VizError> {
        write_png_bytes(path, &self.to_png()?)
    }
}

fn draw_colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    label: &str,
    lo: f64,
    hi: f64,
) -> Result<(), VizError> {
    let mut chart = ChartBuilder::on(area)
        .margin_top(50)
        .margin_bottom(57)
        .margin_right(55)
        .y_label_area_size(0)
        .right_y_label_area_size(45)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(draw_error)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .disable_y_mesh()
        .disable_x_axis()
        .y_desc(label)
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(draw_error)?;
    let steps = 100;
    chart
        .draw_series((0..steps).map(|i| {
            let (a, b) = (lo + (hi - lo) * i as f64 / steps as f64, lo + (hi - lo) * (i + 1) as f64 / steps as f64);
            Rectangle::new([(0.0, a), (1.0, b)], colour_map(i as f64 / (steps - 1) as f64).filled())
        }))
        .map_err(draw_error)?;
    Ok(())
}

fn encode_png(buffer: Vec<u8>, w: u32, h: u32) -> Result<Vec<u8>, VizError> {
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, w, h);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(draw_error)?;
    writer.write_image_data(&buffer).map_err(draw_error)?;
    writer.finish().map_err(draw_error)?;
    Ok(bytes)
}

/// The pixels of an 8-bit RGB PNG, for the tests: (width, height, RGB rows).
#[cfg(test)]
pub(crate) fn decode_rgb(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
    let mut data = vec![0; reader.output_buffer_size().unwrap()];
    let frame = reader.next_frame(&mut data).unwrap();
    assert_eq!((frame.color_type, frame.bit_depth), (png::ColorType::Rgb, png::BitDepth::Eight));
    (frame.width, frame.height, data)
}

/// The number of yellow pixels (the high end of the colour map) in an RGB buffer.
#[cfg(test)]
pub(crate) fn yellow_pixels(rgb: &[u8]) -> usize {
    rgb.chunks_exact(3).filter(|p| p[0] > 200 && p[1] > 200 && p[2] < 80).count()
}

fn write_png_bytes(path: &Path, bytes: &[u8]) -> Result<(), VizError> {
    pinch_core::fs::write_atomic(path, bytes)
        .map_err(|source| VizError::Write { path: path.display().to_string(), source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scatter_renders_a_png_with_coloured_points() {
        let points = (0..200)
            .map(|i| {
                let t = i as f64 / 199.0;
                (t.cos(), t.sin(), t)
            })
            .collect();
        let figure = ColouredScatter {
            title: "test".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            colour_label: "t".into(),
            points,
            size_px: (500, 400),
        };
        let png = figure.to_png().unwrap();
        let (w, h, rgb) = decode_rgb(&png);
        assert_eq!((w, h), (500, 400));
        let yellowish = yellow_pixels(&rgb);
        assert!(yellowish > 50, "the high end of the colour map should appear ({yellowish} px)");
    }

    #[test]
    fn empty_plot_and_unwritable_path_are_errors() {
        let empty = ColouredScatter {
            title: String::new(),
            x_label: String::new(),
            y_label: String::new(),
            colour_label: String::new(),
            points: vec![],
            size_px: (100, 100),
        };
        assert!(matches!(empty.to_png(), Err(VizError::Empty(_))));
        let one = ColouredScatter { points: vec![(0.0, 0.0, 0.0)], ..empty };
        let err = one.write_png(Path::new("/nonexistent-dir/figure.png")).unwrap_err();
        assert!(err.to_string().contains("/nonexistent-dir/figure.png"), "{err}");
    }

    #[test]
    fn colour_map_runs_from_purple_to_yellow() {
        assert_eq!(colour_map(0.0), RGBColor(68, 1, 84));
        assert_eq!(colour_map(1.0), RGBColor(253, 231, 37));
        assert_eq!(colour_map(f64::NAN), colour_map(0.0));
    }
}
