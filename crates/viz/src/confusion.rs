//! Confusion-matrix figures in the form of the paper's Figs. 7 and 8: true label down, predicted
//! label across, each cell shaded by its share of the row and printed with its count.

use super::{VizError, colour_map, draw_error, encode_png, register_font, write_png_bytes};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// Renders a confusion matrix (`counts[true][predicted]`, labels in `labels` order) as PNG bytes.
pub fn confusion_png(title: &str, labels: &[u8], counts: &[Vec<usize>]) -> Result<Vec<u8>, VizError> {
    let n = labels.len();
    if n == 0 {
        return Err(VizError::Empty("the confusion matrix has no classes"));
    }
    if counts.len() != n || counts.iter().any(|row| row.len() != n) {
        return Err(VizError::Draw(format!("the confusion matrix must be {n}×{n}, one row and column per label")));
    }
    register_font();
    let cell = 44u32;
    let (w, h) = (cell * n as u32 + 130, cell * n as u32 + 120);
    let mut buffer = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_error)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0..n, 0..n)
            .map_err(draw_error)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(n)
            .y_labels(n)
            .x_label_formatter(&|_| String::new())
            .y_label_formatter(&|_| String::new())
            .x_desc("predicted label")
            .y_desc("true label")
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(draw_error)?;
        // Tick labels at cell centres: column p, and row t from the top.
        let tick = ("sans-serif", 13).into_font().color(&BLACK).pos(Pos::new(HPos::Center, VPos::Center));
        let half = cell as i32 / 2;
        for (i, label) in labels.iter().enumerate() {
            let (x, y) = chart.backend_coord(&(i, 0));
            root.draw(&Text::new(label.to_string(), (x + half, y + 12), tick.clone())).map_err(draw_error)?;
            let (x, y) = chart.backend_coord(&(0, n - i));
            root.draw(&Text::new(label.to_string(), (x - 14, y + half), tick.clone())).map_err(draw_error)?;
        }
        for (t, row) in counts.iter().enumerate() {
            let total: usize = row.iter().sum();
            let y = n - 1 - t;
            for (p, &count) in row.iter().enumerate() {
                let share = if total == 0 { 0.0 } else { count as f64 / total as f64 };
                chart
                    .draw_series(std::iter::once(Rectangle::new([(p, y), (p + 1, y + 1)], colour_map(share).filled())))
                    .map_err(draw_error)?;
                if count > 0 {
                    let colour = if share > 0.6 { BLACK } else { WHITE };
                    let style = ("sans-serif", 13).into_font().color(&colour).pos(Pos::new(HPos::Center, VPos::Center));
                    let (cx, cy) = chart.backend_coord(&(p, y + 1));
                    root.draw(&Text::new(count.to_string(), (cx + cell as i32 / 2, cy + cell as i32 / 2), style))
                        .map_err(draw_error)?;
                }
            }
        }
        root.present().map_err(draw_error)?;
    }
    encode_png(buffer, w, h)
}

/// Renders and writes a confusion-matrix figure atomically.
pub fn draw_confusion_png(path: &Path, title: &str, labels: &[u8], counts: &[Vec<usize>]) -> Result<(), VizError> {
    write_png_bytes(path, &confusion_png(title, labels, counts)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_diagonal_matrix_draws_bright_cells() {
        let counts = vec![vec![5, 0, 0], vec![1, 4, 0], vec![0, 0, 3]];
        let png = confusion_png("test", &[1, 2, 21], &counts).unwrap();
        let yellow = crate::yellow_pixels(&crate::decode_rgb(&png).2);
        assert!(yellow > 3 * 30 * 30, "three full-share cells are yellow ({yellow} px)");
        assert!(matches!(confusion_png("x", &[1, 2], &counts), Err(VizError::Draw(_))));
        assert!(matches!(confusion_png("x", &[], &[]), Err(VizError::Empty(_))));
    }
}
