//! Point clouds on disk: NumPy `.npy` (N×3, float32 or float64) and PLY (`vertex` with `x`, `y`,
//! `z`; ASCII or binary), the two formats a robotics user opens in one line of Python.
//!
//! Files carry metres unless the caller says millimetres ([`LengthUnit`]); in memory a cloud is
//! always metres. Every write goes to a temporary name first and is renamed into place, so an
//! interrupted run never leaves a half file behind.

use nalgebra::Point3;
use npyz::WriterBuilder;
use pinch_core::PointCloud;
use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{
    Addable, DefaultElement, ElementDef, Encoding, Ply, Property, PropertyAccess, PropertyAccessResult, PropertyDef,
    PropertyType, ScalarType,
};
use ply_rs_bw::writer::Writer;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The length unit of the numbers in a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LengthUnit {
    #[default]
    Metres,
    Millimetres,
}

impl LengthUnit {
    fn to_metres(self) -> f64 {
        match self {
            LengthUnit::Metres => 1.0,
            LengthUnit::Millimetres => 1e-3,
        }
    }
}

/// Why a cloud could not be read or written.
#[derive(Debug, Error)]
pub enum CloudIoError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: not a usable .npy point cloud: {detail}")]
    Npy { path: PathBuf, detail: String },
    #[error("{path}: not a usable PLY point cloud: {detail}")]
    Ply { path: PathBuf, detail: String },
    #[error("{path}: the file holds no points")]
    Empty { path: PathBuf },
    #[error("{path}: point {index} is not finite: {point:?}")]
    NonFinite { path: PathBuf, index: usize, point: [f64; 3] },
    #[error("{path}: point {index} is {point:?} m, beyond the ±3.4e38 m a 32-bit float holds")]
    OutOfRange { path: PathBuf, index: usize, point: [f64; 3] },
    #[error("{path}: unknown point-cloud extension (expected .npy or .ply)")]
    UnknownExtension { path: PathBuf },
    #[error("{path}: {points} points but {colours} colours; a coloured cloud needs one colour per point")]
    ColourCount { path: PathBuf, points: usize, colours: usize },
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> CloudIoError + '_ {
    move |source| CloudIoError::Io { path: path.to_path_buf(), source }
}

/// Reads a `.npy` or `.ply` cloud, chosen by the file's extension.
pub fn read_cloud(path: &Path, unit: LengthUnit) -> Result<PointCloud, CloudIoError> {
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("npy") => read_npy_cloud(path, unit),
        Some("ply") => read_ply_cloud(path, unit),
        _ => Err(CloudIoError::UnknownExtension { path: path.to_path_buf() }),
    }
}

/// Reads an N×3 float32 or float64 `.npy` array (C or Fortran order) of points.
pub fn read_npy_cloud(path: &Path, unit: LengthUnit) -> Result<PointCloud, CloudIoError> {
    let bytes = std::fs::read(path).map_err(io_error(path))?;
    let npy_error = |detail: String| CloudIoError::Npy { path: path.to_path_buf(), detail };
    if bytes.is_empty() {
        return Err(CloudIoError::Empty { path: path.to_path_buf() });
    }
    let npy = npyz::NpyFile::new(&bytes[..]).map_err(|e| npy_error(e.to_string()))?;
    let shape = npy.shape().to_vec();
    if shape.len() != 2 || shape[1] != 3 {
        return Err(npy_error(format!("shape {shape:?}, expected (N, 3)")));
    }
    if let (npyz::DType::Plain(t), Some(offset)) = (npy.dtype(), npy_data_offset(&bytes)) {
        let claimed = shape[0].saturating_mul(3).saturating_mul(t.size_field());
        let held = bytes.len().saturating_sub(offset) as u64;
        if claimed != held {
            return Err(npy_error(format!(
                "the header claims {} rows ({claimed} bytes of data), but the file holds {held} bytes of data",
                shape[0],
            )));
        }
    }
    let order = npy.order();
    let values: Vec<f64> = match npy.dtype() {
        npyz::DType::Plain(t) if t.type_char() == npyz::TypeChar::Float && t.size_field() == 4 => {
            npy.into_vec::<f32>().map_err(|e| npy_error(e.to_string()))?.into_iter().map(f64::from).collect()
        }
        npyz::DType::Plain(t) if t.type_char() == npyz::TypeChar::Float && t.size_field() == 8 => {
            npy.into_vec::<f64>().map_err(|e| npy_error(e.to_string()))?
        }
        other => return Err(npy_error(format!("dtype {}, expected float32 or float64", other.descr()))),
    };
    let n = shape[0] as usize;
    let coord = |i: usize, a: usize| match order {
        npyz::Order::C => values[3 * i + a],
        npyz::Order::Fortran => values[a * n + i],
    };
    let rows = (0..n).map(|i| [coord(i, 0), coord(i, 1), coord(i, 2)]);
    to_cloud(path, rows, unit)
}

/// Where a `.npy` file's data starts: magic (6 bytes), version (2), header length (2 bytes in
/// version 1, 4 in versions 2 and 3, little-endian), header (NumPy's NEP 1 format). npyz reads
/// the data without saying where it ends, so this is what tells bytes after it from the data.
fn npy_data_offset(bytes: &[u8]) -> Option<usize> {
    let field = |range: std::ops::Range<usize>| bytes.get(range);
    match bytes.get(6)? {
        1 => Some(10 + usize::from(u16::from_le_bytes(field(8..10)?.try_into().ok()?))),
        2 | 3 => Some(12 + u32::from_le_bytes(field(8..12)?.try_into().ok()?) as usize),
        _ => None,
    }
}

fn to_cloud(path: &Path, rows: impl Iterator<Item = [f64; 3]>, unit: LengthUnit) -> Result<PointCloud, CloudIoError> {
    let scale = unit.to_metres();
    let mut points = Vec::with_capacity(rows.size_hint().0);
    for (index, p) in rows.enumerate() {
        if !p.iter().all(|c| c.is_finite()) {
            return Err(CloudIoError::NonFinite { path: path.to_path_buf(), index, point: p });
        }
        let point = Point3::new((p[0] * scale) as f32, (p[1] * scale) as f32, (p[2] * scale) as f32);
        if !point.iter().all(|c| c.is_finite()) {
            let metres = p.map(|c| c * scale);
            return Err(CloudIoError::OutOfRange { path: path.to_path_buf(), index, point: metres });
        }
        points.push(point);
    }
    if points.is_empty() {
        return Err(CloudIoError::Empty { path: path.to_path_buf() });
    }
    Ok(PointCloud::new(points))
}

#[derive(Debug, Default)]
struct Vertex([f64; 3]);

impl Vertex {
    fn set(&mut self, name: &str, value: f64) -> PropertyAccessResult {
        match name {
            "x" => self.0[0] = value,
            "y" => self.0[1] = value,
            "z" => self.0[2] = value,
            _ => return PropertyAccessResult::Ignored,
        }
        PropertyAccessResult::Set
    }
}

impl PropertyAccess for Vertex {
    fn new() -> Self {
        Self::default()
    }
    fn set_float(&mut self, name: &str, value: f32) -> PropertyAccessResult {
        self.set(name, f64::from(value))
    }
    fn set_double(&mut self, name: &str, value: f64) -> PropertyAccessResult {
        self.set(name, value)
    }
}

/// Reads the `vertex` element of a PLY file; `x`, `y` and `z` must be `float` or `double`.
pub fn read_ply_cloud(path: &Path, unit: LengthUnit) -> Result<PointCloud, CloudIoError> {
    let file = std::fs::File::open(path).map_err(io_error(path))?;
    if file.metadata().map_err(io_error(path))?.len() == 0 {
        return Err(CloudIoError::Empty { path: path.to_path_buf() });
    }
    let ply_error = |detail: String| CloudIoError::Ply { path: path.to_path_buf(), detail };
    let mut reader = ply_rs_bw::parser::Reader::new(BufReader::new(file));
    let parser = Parser::<Vertex>::new();
    let header = parser.read_header(&mut reader).map_err(|e| ply_error(e.to_string()))?;
    let vertex = header.elements.get("vertex").ok_or_else(|| ply_error("no `vertex` element".into()))?;
    for axis in ["x", "y", "z"] {
        match vertex.properties.get(axis).map(|p| &p.data_type) {
            Some(PropertyType::Scalar(ScalarType::Float | ScalarType::Double)) => {}
            Some(other) => {
                return Err(ply_error(format!("vertex property `{axis}` is {other:?}, expected float or double")));
            }
            None => return Err(ply_error(format!("vertex element has no `{axis}` property (it needs x, y and z)"))),
        }
    }
    let mut vertices = Vec::new();
    for element in header.elements.values() {
        let parsed =
            parser.read_payload_for_element(&mut reader, element, &header).map_err(|e| ply_error(e.to_string()))?;
        if element.name == "vertex" {
            vertices = parsed;
            break;
        }
    }
    to_cloud(path, vertices.into_iter().map(|v| v.0), unit)
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, then a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CloudIoError> {
    pinch_core::fs::write_atomic(path, bytes).map_err(|source| CloudIoError::Io { path: path.to_path_buf(), source })
}

/// Encodes points as an N×3 little-endian float32 `.npy`, metres.
pub fn npy_bytes(points: &[Point3<f32>]) -> Vec<u8> {
    let mut bytes = Vec::new();
    let mut writer = npyz::WriteOptions::new()
        .default_dtype()
        .shape(&[points.len() as u64, 3])
        .writer(&mut bytes)
        .begin_nd()
        .expect("writing to memory cannot fail");
    writer.extend(points.iter().flat_map(|p| [p.x, p.y, p.z])).expect("writing to memory cannot fail");
    writer.finish().expect("writing to memory cannot fail");
    bytes
}

/// Writes points as an N×3 float32 `.npy`, metres.
pub fn write_npy_cloud(path: &Path, points: &[Point3<f32>]) -> Result<(), CloudIoError> {
    write_atomic(path, &npy_bytes(points))
}

/// Writes a binary PLY of points (metres, `float`) with one `red`/`green`/`blue` colour each.
pub fn write_coloured_ply(path: &Path, points: &[Point3<f32>], colours: &[[u8; 3]]) -> Result<(), CloudIoError> {
    if points.len() != colours.len() {
        let (points, colours) = (points.len(), colours.len());
        return Err(CloudIoError::ColourCount { path: path.to_path_buf(), points, colours });
    }
    let mut ply = Ply::<DefaultElement>::new();
    ply.header.encoding = Encoding::BinaryLittleEndian;
    let mut vertex = ElementDef::new("vertex".to_string());
    for (name, kind) in [("x", ScalarType::Float), ("y", ScalarType::Float), ("z", ScalarType::Float)]
        .into_iter()
        .chain([("red", ScalarType::UChar), ("green", ScalarType::UChar), ("blue", ScalarType::UChar)])
    {
        vertex.properties.add(PropertyDef::new(name.to_string(), PropertyType::Scalar(kind)));
    }
    ply.header.elements.add(vertex);
    let rows = points.iter().zip(colours).map(|(p, c)| {
        let mut row = DefaultElement::new();
        row.insert("x".into(), Property::Float(p.x));
        row.insert("y".into(), Property::Float(p.y));
        row.insert("z".into(), Property::Float(p.z));
        row.insert("red".into(), Property::UChar(c[0]));
        row.insert("green".into(), Property::UChar(c[1]));
        row.insert("blue".into(), Property::UChar(c[2]));
        row
    });
    ply.payload.insert("vertex".to_string(), rows.collect());
    let mut bytes = Vec::new();
    Writer::new()
        .write_ply(&mut bytes, &mut ply)
        .map_err(|e| CloudIoError::Ply { path: path.to_path_buf(), detail: e.to_string() })?;
    write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Vec<Point3<f32>> {
        vec![Point3::new(0.001, -0.002, 0.0155), Point3::new(-0.004, 0.0, 0.012), Point3::new(0.0, 0.0, 0.0)]
    }

    #[test]
    fn npy_round_trip_and_millimetres() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cloud.npy");
        write_npy_cloud(&path, &sample()).unwrap();
        assert_eq!(read_cloud(&path, LengthUnit::Metres).unwrap().points_m, sample());
        let mm = read_npy_cloud(&path, LengthUnit::Millimetres).unwrap();
        assert!((mm.points_m[0].z - 0.0155e-3).abs() < 1e-9);
    }

    #[test]
    fn npy_float64_fortran_order() {
        // np.asfortranarray(np.array([[1,2,3],[4,5,6]], dtype='<f8')) saved with np.save.
        let header = "{'descr': '<f8', 'fortran_order': True, 'shape': (2, 3), }";
        let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
        let padded = format!("{header:<117}\n");
        bytes.extend((padded.len() as u16).to_le_bytes());
        bytes.extend(padded.as_bytes());
        for v in [1.0f64, 4.0, 2.0, 5.0, 3.0, 6.0] {
            bytes.extend(v.to_le_bytes());
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.npy");
        std::fs::write(&path, bytes).unwrap();
        let cloud = read_npy_cloud(&path, LengthUnit::Metres).unwrap();
        assert_eq!(cloud.points_m, vec![Point3::new(1.0, 2.0, 3.0), Point3::new(4.0, 5.0, 6.0)]);
    }

    #[test]
    fn bad_npy_files_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let empty = dir.path().join("empty.npy");
        std::fs::write(&empty, b"").unwrap();
        assert!(matches!(read_cloud(&empty, LengthUnit::Metres), Err(CloudIoError::Empty { .. })));
        let no_rows = dir.path().join("none.npy");
        write_npy_cloud(&no_rows, &[]).unwrap();
        assert!(matches!(read_cloud(&no_rows, LengthUnit::Metres), Err(CloudIoError::Empty { .. })));
        let nan = dir.path().join("nan.npy");
        write_npy_cloud(&nan, &[Point3::new(0.0, f32::NAN, 0.0)]).unwrap();
        let err = read_cloud(&nan, LengthUnit::Metres).unwrap_err();
        assert!(err.to_string().contains("point 0 is not finite"), "{err}");
        let garbage = dir.path().join("garbage.npy");
        std::fs::write(&garbage, b"hello").unwrap();
        assert!(matches!(read_cloud(&garbage, LengthUnit::Metres), Err(CloudIoError::Npy { .. })));
        let missing = dir.path().join("missing.npy");
        assert!(read_cloud(&missing, LengthUnit::Metres).unwrap_err().to_string().contains("missing.npy"));
        // A header that claims far more rows than the file holds (its padding keeps its length).
        let two = npy_bytes(&[Point3::new(0.0, 0.0, 0.01); 2]);
        let (shape, padding) = (b"(2, 3", b"          ");
        let find = |needle: &[u8]| two.windows(needle.len()).position(|w| w == needle).unwrap();
        let (at_shape, at_padding) = (find(shape), find(padding));
        let lying_bytes =
            [&two[..at_shape], b"(900000000000, 3", &two[at_shape + shape.len()..at_padding], &two[at_padding + 11..]]
                .concat();
        assert_eq!(lying_bytes.len(), two.len());
        let lying = dir.path().join("lying.npy");
        std::fs::write(&lying, lying_bytes).unwrap();
        let err = read_cloud(&lying, LengthUnit::Metres).unwrap_err().to_string();
        assert!(err.contains("lying.npy") && err.contains("claims 900000000000 rows"), "{err}");
        let trailing = dir.path().join("trailing.npy");
        std::fs::write(&trailing, [two.as_slice(), &[0u8; 5]].concat()).unwrap();
        let err = read_cloud(&trailing, LengthUnit::Metres).unwrap_err().to_string();
        assert!(
            err.contains("trailing.npy") && err.contains("claims 2 rows (24 bytes") && err.contains("29 bytes"),
            "{err}"
        );
        assert!(matches!(
            read_cloud(Path::new("a.xyz"), LengthUnit::Metres),
            Err(CloudIoError::UnknownExtension { .. })
        ));
    }

    #[test]
    fn ply_round_trip_and_ascii() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cloud.ply");
        write_coloured_ply(&path, &sample(), &[[255, 0, 0]; 3]).unwrap();
        assert_eq!(read_cloud(&path, LengthUnit::Metres).unwrap().points_m, sample());
        let uneven = dir.path().join("uneven.ply");
        let err = write_coloured_ply(&uneven, &sample(), &[[255, 0, 0]; 2]).unwrap_err().to_string();
        assert!(err.contains("uneven.ply") && err.contains("3 points but 2 colours"), "{err}");
        assert!(!uneven.exists());
        let ascii = dir.path().join("ascii.ply");
        std::fs::write(
            &ascii,
            "ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\n\
             property float intensity\nend_header\n1 2 3 0.5\n4 5 6 0.5\n",
        )
        .unwrap();
        let cloud = read_ply_cloud(&ascii, LengthUnit::Millimetres).unwrap();
        assert!((cloud.points_m[1].z - 0.006).abs() < 1e-9);
        // Finite in f64, but beyond f32: named as out of range, not as "not finite".
        let huge = dir.path().join("huge.ply");
        let header = "ply\nformat ascii 1.0\nelement vertex 1\nproperty double x\nproperty double y\nproperty double z\nend_header\n";
        std::fs::write(&huge, format!("{header}1e300 0 0\n")).unwrap();
        let err = read_ply_cloud(&huge, LengthUnit::Metres).unwrap_err().to_string();
        assert!(err.contains("huge.ply") && err.contains("point 0") && err.contains("32-bit float"), "{err}");
    }

    #[test]
    fn ply_without_xyz_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("noz.ply");
        std::fs::write(
            &path,
            "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
        )
        .unwrap();
        let err = read_cloud(&path, LengthUnit::Metres).unwrap_err();
        assert!(err.to_string().contains("no `z` property"), "{err}");
        let ints = dir.path().join("int.ply");
        std::fs::write(&ints, "ply\nformat ascii 1.0\nelement vertex 1\nproperty int x\nproperty int y\nproperty int z\nend_header\n1 2 3\n").unwrap();
        assert!(read_cloud(&ints, LengthUnit::Metres).unwrap_err().to_string().contains("expected float or double"));
        let faces = dir.path().join("faces.ply");
        std::fs::write(
            &faces,
            "ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n",
        )
        .unwrap();
        assert!(read_cloud(&faces, LengthUnit::Metres).unwrap_err().to_string().contains("no `vertex` element"));
    }
}
