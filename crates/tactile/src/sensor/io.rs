//! PNG files of the sensor: pinch's 16-bit radial depth in micrometres, the real sensor's 8-bit
//! depth encoding, 8-bit RGB frames and 8-bit single-channel images (contact masks, labels).
//!
//! Every write is atomic: the image goes to a temporary name in the target folder, which is then
//! renamed over the target, so an interrupted run never leaves a half-written file.

use super::{Calibration, SensorError, check_size};
use pinch_core::{RadialDepth, RgbImage};
use png::{BitDepth, ColorType};
use std::io::Cursor;
use std::path::Path;

const UM_PER_M: f32 = 1e6;

/// Write `bytes` to `path` atomically (temporary file in the same folder, then rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SensorError> {
    pinch_core::fs::write_atomic(path, bytes).map_err(|source| SensorError::Write { path: path.to_path_buf(), source })
}

/// A decoded PNG: palettes and grey levels below 8 bits expanded, 16-bit samples big-endian.
struct Png {
    width: u32,
    height: u32,
    color: ColorType,
    depth: BitDepth,
    data: Vec<u8>,
}

impl Png {
    fn kind(&self) -> String {
        format!("{:?} {}-bit", self.color, self.depth as u8)
    }
}

fn encode_png(
    path: &Path,
    (width, height): (u32, u32),
    color: ColorType,
    depth: BitDepth,
    data: &[u8],
) -> Result<(), SensorError> {
    let failed =
        |e: png::EncodingError| SensorError::Write { path: path.to_path_buf(), source: std::io::Error::other(e) };
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, width, height);
    encoder.set_color(color);
    encoder.set_depth(depth);
    let mut writer = encoder.write_header().map_err(failed)?;
    writer.write_image_data(data).map_err(failed)?;
    writer.finish().map_err(failed)?;
    write_atomic(path, &bytes)
}

fn decode_png(path: &Path) -> Result<Png, SensorError> {
    let bytes = std::fs::read(path).map_err(|source| SensorError::Read { path: path.to_path_buf(), source })?;
    let unreadable =
        |detail: String| SensorError::Png { path: path.to_path_buf(), detail: format!("not a readable PNG: {detail}") };
    let mut decoder = png::Decoder::new(Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().map_err(|e| unreadable(e.to_string()))?;
    let (width, height) = (reader.info().width, reader.info().height);
    if width > super::MAX_IMAGE_SIDE_PX || height > super::MAX_IMAGE_SIDE_PX {
        return Err(SensorError::Png {
            path: path.to_path_buf(),
            detail: format!("{width}×{height} px; a sensor frame has at most {} px a side", super::MAX_IMAGE_SIDE_PX),
        });
    }
    let size = reader.output_buffer_size().ok_or_else(|| unreadable("the image is too large".into()))?;
    let mut data = vec![0; size];
    let frame = reader.next_frame(&mut data).map_err(|e| unreadable(e.to_string()))?;
    data.truncate(frame.buffer_size());
    Ok(Png { width: frame.width, height: frame.height, color: frame.color_type, depth: frame.bit_depth, data })
}

fn wrong_kind(path: &Path, image: &Png, expected: &str) -> SensorError {
    SensorError::Png {
        path: path.to_path_buf(),
        detail: format!("holds a {} image, expected {expected}", image.kind()),
    }
}

/// The image if it is `color` at `depth` bits, else an error naming what it holds.
fn expect_kind(path: &Path, image: Png, color: ColorType, depth: BitDepth, expected: &str) -> Result<Png, SensorError> {
    if image.color == color && image.depth == depth { Ok(image) } else { Err(wrong_kind(path, &image, expected)) }
}

/// Write radial depth as a 16-bit grayscale PNG in micrometres (0 = no reading). Radii must lie
/// in [0, 65.535] mm.
pub fn write_depth_png_um(path: &Path, depth: &RadialDepth) -> Result<(), SensorError> {
    let mut data = Vec::with_capacity(2 * depth.r_m().len());
    for (i, &r) in depth.r_m().iter().enumerate() {
        if r.is_nan() {
            data.extend([0, 0]);
            continue;
        }
        let um = (r * UM_PER_M).round();
        if !(1.0..=65535.0).contains(&um) {
            return Err(SensorError::OutOfRange {
                what: path.display().to_string(),
                value_m: r,
                u: (i % depth.width() as usize) as u32,
                v: (i / depth.width() as usize) as u32,
                expected: "16-bit micrometres hold radii in [1 µm, 65.535 mm]",
            });
        }
        data.extend((um as u16).to_be_bytes());
    }
    encode_png(path, (depth.width(), depth.height()), ColorType::Grayscale, BitDepth::Sixteen, &data)
}

/// Read a 16-bit grayscale PNG of radial depth in micrometres (0 = no reading → NaN).
pub fn read_depth_png_um(path: &Path) -> Result<RadialDepth, SensorError> {
    let gray = expect_kind(
        path,
        decode_png(path)?,
        ColorType::Grayscale,
        BitDepth::Sixteen,
        "16-bit grayscale radial depth in µm",
    )?;
    let um = gray.data.chunks_exact(2).map(|b| u16::from_be_bytes([b[0], b[1]]));
    let r = um.map(|um| if um == 0 { f32::NAN } else { um as f32 / UM_PER_M }).collect();
    Ok(RadialDepth::new(gray.width, gray.height, r).expect("sized"))
}

/// Write radial depth in the real sensor's 8-bit encoding: 0..255 linearly over the calibration's
/// `depth_encoding` range, radii outside it clipped (as the sensor saturates), no reading as 0.
pub fn write_depth_densetact_png(path: &Path, depth: &RadialDepth, calib: &Calibration) -> Result<(), SensorError> {
    check_size(&path.display().to_string(), (calib.width(), calib.height()), (depth.width(), depth.height()))?;
    let (lo, hi) = calib.encoding_range_m();
    let scale = 255.0 / (hi - lo);
    let data = depth
        .r_m()
        .iter()
        .map(|&r| if r.is_nan() { 0 } else { ((r as f64 - lo) * scale).round().clamp(0.0, 255.0) as u8 })
        .collect::<Vec<u8>>();
    encode_png(path, (depth.width(), depth.height()), ColorType::Grayscale, BitDepth::Eight, &data)
}

/// Read the real sensor's 8-bit radial depth encoding: pixels inside the image circle decode to
/// `min + value/255 · (max − min)`, pixels outside it to NaN.
pub fn read_depth_densetact_png(path: &Path, calib: &Calibration) -> Result<RadialDepth, SensorError> {
    let gray =
        expect_kind(path, decode_png(path)?, ColorType::Grayscale, BitDepth::Eight, "8-bit grayscale DenseTact depth")?;
    check_size(&path.display().to_string(), (calib.width(), calib.height()), (gray.width, gray.height))?;
    let (lo, hi) = calib.encoding_range_m();
    let step = (hi - lo) / 255.0;
    let mut depth = calib.reference_depth();
    for (r, &value) in depth.r_m_mut().iter_mut().zip(&gray.data) {
        if r.is_finite() {
            *r = (lo + value as f64 * step) as f32;
        }
    }
    Ok(depth)
}

/// Write an 8-bit RGB PNG.
pub fn write_rgb_png(path: &Path, rgb: &RgbImage) -> Result<(), SensorError> {
    encode_png(path, (rgb.width(), rgb.height()), ColorType::Rgb, BitDepth::Eight, rgb.data())
}

/// Read an 8-bit RGB PNG (an RGBA one loses its alpha).
pub fn read_rgb_png(path: &Path) -> Result<RgbImage, SensorError> {
    let image = decode_png(path)?;
    let data = match (image.color, image.depth) {
        (ColorType::Rgb, BitDepth::Eight) => image.data,
        (ColorType::Rgba, BitDepth::Eight) => image.data.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect(),
        _ => return Err(wrong_kind(path, &image, "8-bit RGB")),
    };
    Ok(RgbImage::new(image.width, image.height, data).expect("sized"))
}

/// Write an 8-bit single-channel PNG (a contact mask or a label image), `data` row-major.
pub fn write_gray8_png(path: &Path, width: u32, height: u32, data: &[u8]) -> Result<(), SensorError> {
    let expected = width as usize * height as usize;
    if data.len() != expected {
        return Err(SensorError::Png {
            path: path.to_path_buf(),
            detail: format!("{} values for a {width}×{height} image, expected {expected}", data.len()),
        });
    }
    encode_png(path, (width, height), ColorType::Grayscale, BitDepth::Eight, data)
}

/// Read an 8-bit single-channel PNG: (width, height, row-major values).
pub fn read_gray8_png(path: &Path) -> Result<(u32, u32, Vec<u8>), SensorError> {
    let gray = expect_kind(path, decode_png(path)?, ColorType::Grayscale, BitDepth::Eight, "8-bit grayscale")?;
    Ok((gray.width, gray.height, gray.data))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_um_round_trip_and_nan() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.png");
        let depth = RadialDepth::new(3, 1, vec![0.0155, f32::NAN, 0.0123456]).unwrap();
        write_depth_png_um(&path, &depth).unwrap();
        let back = read_depth_png_um(&path).unwrap();
        assert!((back.r_m()[0] - 0.0155).abs() < 1e-9);
        assert!(back.r_m()[1].is_nan());
        assert!((back.r_m()[2] - 0.0123456).abs() < 0.6e-6);
        let too_far = RadialDepth::new(1, 1, vec![0.07]).unwrap();
        assert!(write_depth_png_um(&path, &too_far).is_err());
    }

    #[test]
    fn depth_um_is_stored_big_endian_as_png_requires() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.png");
        write_depth_png_um(&path, &RadialDepth::new(1, 1, vec![258e-6]).unwrap()).unwrap();
        let image = decode_png(&path).unwrap();
        assert_eq!((image.color, image.depth, image.data), (ColorType::Grayscale, BitDepth::Sixteen, vec![1, 2]));
    }

    #[test]
    fn an_rgba_png_reads_as_rgb() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rgba.png");
        encode_png(&path, (2, 1), ColorType::Rgba, BitDepth::Eight, &[1, 2, 3, 255, 4, 5, 6, 0]).unwrap();
        assert_eq!(read_rgb_png(&path).unwrap().data(), &[1, 2, 3, 4, 5, 6]);
        let err = read_gray8_png(&path).unwrap_err().to_string();
        assert!(err.contains("rgba.png") && err.contains("Rgba 8-bit") && err.contains("8-bit grayscale"), "{err}");
    }

    #[test]
    fn densetact_encoding_round_trip_within_one_step() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d8.png");
        let calib = Calibration::densetact_default();
        let mut depth = calib.reference_depth();
        for (i, r) in depth.r_m_mut().iter_mut().enumerate() {
            if r.is_finite() {
                *r = 0.0125 + (i % 400) as f32 * 1e-5;
            }
        }
        write_depth_densetact_png(&path, &depth, &calib).unwrap();
        let back = read_depth_densetact_png(&path, &calib).unwrap();
        let step = (0.01688 - 0.01223) / 255.0;
        for (a, b) in depth.r_m().iter().zip(back.r_m()) {
            assert_eq!(a.is_nan(), b.is_nan());
            if a.is_finite() {
                assert!((a - b).abs() as f64 <= step / 2.0 + 1e-7, "{a} vs {b}");
            }
        }
    }

    #[test]
    fn wrong_files_name_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let garbage = dir.path().join("garbage.png");
        std::fs::write(&garbage, b"not a png").unwrap();
        let err = read_depth_png_um(&garbage).unwrap_err().to_string();
        assert!(err.contains("garbage.png"), "{err}");
        let rgb_path = dir.path().join("rgb.png");
        write_rgb_png(&rgb_path, &RgbImage::zeros(2, 2)).unwrap();
        assert_eq!(read_rgb_png(&rgb_path).unwrap(), RgbImage::zeros(2, 2));
        let err = read_depth_png_um(&rgb_path).unwrap_err().to_string();
        assert!(err.contains("rgb.png") && err.contains("16-bit"), "{err}");
        let missing = dir.path().join("missing.png");
        assert!(read_rgb_png(&missing).unwrap_err().to_string().contains("missing.png"));
        let err = read_depth_densetact_png(&rgb_path, &Calibration::densetact_default()).unwrap_err().to_string();
        assert!(err.contains("rgb.png"), "{err}");
    }
}
