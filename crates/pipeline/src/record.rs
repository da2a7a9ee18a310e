//! Attempt records: one JSON object per line (JSON Lines), flushed to disk when its attempt
//! ends, so a killed run keeps every finished attempt.
//!
//! The first line is a [`RunHeader`] naming the configuration; `--resume` refuses a file whose
//! header differs. A kill can leave at most one unterminated last line, which resuming cuts off
//! (and readers skip) rather than taking it for a record.

use crate::{Outcome, Prediction, State};
use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Time spent in one state, and why it was left.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateVisit {
    pub state: State,
    pub duration_s: f64,
    /// Why the machine left this state (the transition's reason, as logged).
    pub exit_reason: String,
}

/// Everything that happened in one attempt.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttemptRecord {
    pub attempt: usize,
    pub states: Vec<StateVisit>,
    /// Whether perception found a cluster after the lift (`None`: the grasp never happened).
    pub grasp_sensed: Option<bool>,
    /// Labels of the objects really between the fingertips (simulation only; for scoring): at
    /// the classification, when the object was lost in control, or else after the lift.
    pub ground_truth_labels: Option<Vec<u8>>,
    /// The prediction the machine acted on.
    pub prediction: Option<Prediction>,
    /// The prediction from the right fingertip alone (the paper's setting).
    #[serde(default)]
    pub prediction_right_only: Option<Prediction>,
    /// The prediction from both fingertips (late fusion of their class probabilities).
    #[serde(default)]
    pub prediction_both: Option<Prediction>,
    pub control_steps: Option<usize>,
    /// Of `control_steps`, those led by the left fingertip while the right one saw no contact
    /// (both sensors in use; 0 in records written before this field).
    #[serde(default)]
    pub left_led_control_steps: usize,
    /// The held object's extent along the line through both fingertip centres at the
    /// classification, metres ([`pinch_control::pinch_extent_m`]: from the joints and both
    /// dents); None where neither fingertip saw a contact there, or in records written before
    /// this field.
    #[serde(default)]
    pub pinch_extent_m: Option<f64>,
    /// How many times the hold was loosened and closed again to keep one of several held objects
    /// (the `singulate` state; 0 in records written before it). The predictions and the ground
    /// truth above are those of the last classification.
    #[serde(default)]
    pub singulations: usize,
    pub outcome: Outcome,
    /// Frames saved during the attempt.
    pub frames: Vec<PathBuf>,
    /// What the backend adds (the simulator: which objects left the bowl), keyed by name.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub backend: std::collections::BTreeMap<String, serde_json::Value>,
}

/// The first line of a record file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunHeader {
    /// `pinch-run` and a format version.
    pub format: String,
    /// A digest of everything that changes the run's random stream or behaviour (backend,
    /// seed, model, configs): resuming requires it to match.
    pub configuration: String,
}

impl RunHeader {
    pub const FORMAT: &'static str = "pinch-run/1";

    pub fn new(configuration: impl Into<String>) -> Self {
        Self { format: Self::FORMAT.into(), configuration: configuration.into() }
    }
}

#[derive(Debug, Error)]
pub enum RecordError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}, line {line}: not a pinch record: {detail}")]
    Parse { path: PathBuf, line: usize, detail: String },
    #[error("{path}: attempt {attempt} cannot be written as JSON (is a frame path not UTF-8?): {detail}")]
    Unwritable { path: PathBuf, attempt: usize, detail: String },
    #[error("{path} exists; pass --resume to continue it or choose another output folder")]
    Exists { path: PathBuf },
    #[error(
        "{path} was written by a different configuration ({found}); this run is ({expected}), so it cannot be resumed"
    )]
    Mismatch { path: PathBuf, expected: String, found: String },
}

/// Appends records to a JSON Lines file.
#[derive(Debug)]
pub struct RecordWriter {
    path: PathBuf,
    file: File,
    written: usize,
}

impl RecordWriter {
    /// Starts a new record file; refuses to overwrite one.
    pub fn create(path: &Path, header: &RunHeader) -> Result<Self, RecordError> {
        let io = |source| RecordError::Io { path: path.to_owned(), source };
        let file = OpenOptions::new().write(true).create_new(true).open(path).map_err(|e| {
            if e.kind() == std::io::ErrorKind::AlreadyExists {
                RecordError::Exists { path: path.to_owned() }
            } else {
                io(e)
            }
        })?;
        let mut writer = Self { path: path.to_owned(), file, written: 0 };
        writer.append_line(&serde_json::to_string(header).expect("a header serialises"))?;
        Ok(writer)
    }

    /// Reopens a record file for `--resume`: checks the header, cuts off an unterminated last
    /// line, and returns the writer with the finished records.
    pub fn resume(path: &Path, header: &RunHeader) -> Result<(Self, Vec<AttemptRecord>), RecordError> {
        let (found, records, complete_len) = read_records(path)?;
        if found != *header {
            return Err(RecordError::Mismatch {
                path: path.to_owned(),
                expected: header.configuration.clone(),
                found: found.configuration,
            });
        }
        let io = |source| RecordError::Io { path: path.to_owned(), source };
        let file = OpenOptions::new().write(true).open(path).map_err(io)?;
        file.set_len(complete_len).map_err(io)?;
        let mut file = file;
        std::io::Seek::seek(&mut file, std::io::SeekFrom::End(0)).map_err(io)?;
        Ok((Self { path: path.to_owned(), file, written: records.len() }, records))
    }

    /// Writes one record and flushes it to disk.
    pub fn append(&mut self, record: &AttemptRecord) -> Result<(), RecordError> {
        // Serialising fails only on a frame path that is not UTF-8.
        let line = serde_json::to_string(record).map_err(|e| RecordError::Unwritable {
            path: self.path.clone(),
            attempt: record.attempt,
            detail: e.to_string(),
        })?;
        self.append_line(&line)?;
        self.written += 1;
        Ok(())
    }

    fn append_line(&mut self, line: &str) -> Result<(), RecordError> {
        let io = |source| RecordError::Io { path: self.path.clone(), source };
        self.file.write_all(format!("{line}\n").as_bytes()).map_err(io)?;
        self.file.sync_data().map_err(|source| RecordError::Io { path: self.path.clone(), source })
    }

    /// Records in the file (resumed ones included).
    pub fn written(&self) -> usize {
        self.written
    }
}

/// Reads a record file: its header, its complete records, and the byte length they span.
pub fn read_records(path: &Path) -> Result<(RunHeader, Vec<AttemptRecord>, u64), RecordError> {
    let io = |source| RecordError::Io { path: path.to_owned(), source };
    let mut reader = BufReader::new(File::open(path).map_err(io)?);
    let parse = |line: usize, detail: String| RecordError::Parse { path: path.to_owned(), line, detail };
    let mut header = None;
    let mut records = Vec::new();
    let (mut complete_len, mut line_no, mut buffer) = (0u64, 0usize, String::new());
    loop {
        buffer.clear();
        let n = reader.read_line(&mut buffer).map_err(io)?;
        if n == 0 || !buffer.ends_with('\n') {
            break; // end of file, or a line cut short by a kill
        }
        line_no += 1;
        if header.is_none() {
            header = Some(serde_json::from_str::<RunHeader>(&buffer).map_err(|e| parse(line_no, e.to_string()))?);
        } else {
            records.push(serde_json::from_str::<AttemptRecord>(&buffer).map_err(|e| parse(line_no, e.to_string()))?);
        }
        complete_len += n as u64;
    }
    let header = header.ok_or_else(|| parse(1, "the file has no header line".into()))?;
    if header.format != RunHeader::FORMAT {
        return Err(parse(1, format!("format `{}`, expected `{}`", header.format, RunHeader::FORMAT)));
    }
    Ok((header, records, complete_len))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(attempt: usize) -> AttemptRecord {
        AttemptRecord {
            attempt,
            states: vec![StateVisit { state: State::Detect, duration_s: 0.1, exit_reason: "frame adequate".into() }],
            grasp_sensed: Some(true),
            ground_truth_labels: Some(vec![3]),
            prediction: Some(Prediction::new(3, 0.9)),
            prediction_right_only: Some(Prediction::new(3, 0.9)),
            prediction_both: Some(Prediction {
                label: 3,
                confidence: 0.95,
                probabilities: [(3, 0.95), (8, 0.05)].into(),
            }),
            control_steps: Some(7),
            left_led_control_steps: 0,
            pinch_extent_m: None,
            singulations: 0,
            outcome: Outcome::Sorted { label: 3 },
            frames: vec![],
            backend: Default::default(),
        }
    }

    #[test]
    fn a_killed_run_keeps_its_finished_records_and_resumes() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("attempts.jsonl");
        let header = RunHeader::new("sim seed=1");
        let mut writer = RecordWriter::create(&path, &header).unwrap();
        writer.append(&record(0)).unwrap();
        writer.append(&record(1)).unwrap();
        drop(writer);
        // A kill in the middle of the third write.
        let mut file = OpenOptions::new().append(true).open(&path).unwrap();
        file.write_all(br#"{"attempt":2,"states":[{"sta"#).unwrap();
        drop(file);
        let (_, records, _) = read_records(&path).unwrap();
        assert_eq!(records.len(), 2);
        let (mut writer, resumed) = RecordWriter::resume(&path, &header).unwrap();
        assert_eq!((resumed, writer.written()), (vec![record(0), record(1)], 2));
        writer.append(&record(2)).unwrap();
        let (_, records, _) = read_records(&path).unwrap();
        assert_eq!(records.iter().map(|r| r.attempt).collect::<Vec<_>>(), vec![0, 1, 2]);
    }

    #[test]
    fn a_file_of_another_record_format_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("attempts.jsonl");
        std::fs::write(&path, "{\"format\":\"pinch-run/9\",\"configuration\":\"x\"}\n").unwrap();
        let err = read_records(&path).unwrap_err().to_string();
        assert!(err.contains("attempts.jsonl") && err.contains("`pinch-run/9`, expected `pinch-run/1`"), "{err}");
    }

    #[cfg(unix)]
    #[test]
    fn a_record_with_a_frame_path_json_cannot_hold_is_an_error() {
        use std::os::unix::ffi::OsStrExt;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("attempts.jsonl");
        let mut writer = RecordWriter::create(&path, &RunHeader::new("x")).unwrap();
        let mut bad = record(4);
        bad.frames = vec![PathBuf::from(std::ffi::OsStr::from_bytes(b"/tmp/\xff/frame.png"))];
        let err = writer.append(&bad).unwrap_err().to_string();
        assert!(err.contains("attempts.jsonl") && err.contains("attempt 4"), "{err}");
        writer.append(&record(5)).unwrap();
        assert_eq!(read_records(&path).unwrap().1.len(), 1, "the failed record left nothing behind");
    }

    #[test]
    fn refuses_to_overwrite_or_to_resume_another_configuration() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("attempts.jsonl");
        RecordWriter::create(&path, &RunHeader::new("a")).unwrap();
        assert!(matches!(RecordWriter::create(&path, &RunHeader::new("a")), Err(RecordError::Exists { .. })));
        let err = RecordWriter::resume(&path, &RunHeader::new("b")).unwrap_err();
        assert!(err.to_string().contains("different configuration"), "{err}");
        std::fs::write(&path, "not json\n").unwrap();
        assert!(matches!(read_records(&path), Err(RecordError::Parse { line: 1, .. })));
    }
}
