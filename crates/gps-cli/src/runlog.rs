//! The run log: JSON messages with JSON Schemas, written to `run.mcap` for any MCAP reader and
//! Foxglove.
//!
//! Each iteration's messages are kept as a segment file in the run folder
//! (`log/iteration-NNNN.json.zst`: the records as one JSON array, zstd-compressed, which any
//! zstd tool or Python's `zstandard` opens; compressed because as text the segments of a valve
//! run took 24 MB, four times its `run.mcap`); `run.mcap` is rebuilt from all segments after
//! every iteration (atomically). A resumed run therefore writes exactly the log an
//! uninterrupted one writes. Segments of earlier versions (`log/iteration-NNNN.json`,
//! uncompressed) are still read.
//! Message times are simulated or iteration-based, never wall-clock, so logs are deterministic.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::atomic::write_atomic;
use crate::error::CliError;

/// The message types of the log, each with its JSON Schema.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Schema {
    Metrics,
    Correspondence,
    SampleTrajectory,
    SceneUpdate,
    Log,
}

impl Schema {
    const ALL: [Schema; 5] = [
        Schema::Metrics,
        Schema::Correspondence,
        Schema::SampleTrajectory,
        Schema::SceneUpdate,
        Schema::Log,
    ];

    /// The schema name (Foxglove's well-known names where one exists).
    pub fn name(self) -> &'static str {
        match self {
            Schema::Metrics => "gps.IterationMetrics",
            Schema::Correspondence => "gps.CorrespondenceWeights",
            Schema::SampleTrajectory => "gps.SampleTrajectory",
            Schema::SceneUpdate => "foxglove.SceneUpdate",
            Schema::Log => "foxglove.Log",
        }
    }

    /// The JSON Schema document.
    pub fn json_schema(self) -> &'static str {
        match self {
            Schema::Metrics => include_str!("../schemas/gps.IterationMetrics.json"),
            Schema::Correspondence => include_str!("../schemas/gps.CorrespondenceWeights.json"),
            Schema::SampleTrajectory => include_str!("../schemas/gps.SampleTrajectory.json"),
            Schema::SceneUpdate => include_str!("../schemas/foxglove.SceneUpdate.json"),
            Schema::Log => include_str!("../schemas/foxglove.Log.json"),
        }
    }
}

/// One message: its topic, schema, log time in nanoseconds and JSON body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogRecord {
    pub topic: String,
    pub schema: Schema,
    pub log_time_ns: u64,
    pub message: serde_json::Value,
}

/// A Foxglove timestamp `{sec, nsec}`.
pub fn timestamp(ns: u64) -> serde_json::Value {
    serde_json::json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// A `foxglove.Log` record at info level.
pub fn log_line(log_time_ns: u64, message: String) -> LogRecord {
    LogRecord {
        topic: "/log".into(),
        schema: Schema::Log,
        log_time_ns,
        message: serde_json::json!({
            "timestamp": timestamp(log_time_ns),
            "level": 2,
            "message": message,
            "name": "gps-cli",
            "file": "",
            "line": 0,
        }),
    }
}

/// The zstd level of the segments (zstd's default: about a quarter of the JSON's size, in
/// a few milliseconds per iteration).
const SEGMENT_ZSTD_LEVEL: i32 = 3;

/// The segment file of one iteration.
pub fn segment_path(run_dir: &Path, iteration: usize) -> PathBuf {
    run_dir
        .join("log")
        .join(format!("iteration-{iteration:04}.json.zst"))
}

/// Where versions before the compressed segments kept one iteration's (plain JSON).
fn uncompressed_segment_path(run_dir: &Path, iteration: usize) -> PathBuf {
    run_dir
        .join("log")
        .join(format!("iteration-{iteration:04}.json"))
}

/// Saves one iteration's records as its segment (atomically).
pub fn write_segment(
    run_dir: &Path,
    iteration: usize,
    records: &[LogRecord],
) -> Result<(), CliError> {
    let path = segment_path(run_dir, iteration);
    std::fs::create_dir_all(run_dir.join("log")).map_err(|e| CliError::file(&path, e))?;
    let json = serde_json::to_vec(records).map_err(|e| CliError::file(&path, e))?;
    let bytes = zstd::encode_all(&json[..], SEGMENT_ZSTD_LEVEL)
        .map_err(|e| CliError::file(&path, format!("cannot compress: {e}")))?;
    write_atomic(&path, &bytes)
}

/// Reads one iteration's segment, from its compressed file or else from the plain JSON an
/// earlier version wrote; `None` if there is neither. Returns the file read with the records.
pub fn read_segment(
    run_dir: &Path,
    iteration: usize,
) -> Result<Option<(PathBuf, Vec<LogRecord>)>, CliError> {
    let path = segment_path(run_dir, iteration);
    let json = match std::fs::read(&path) {
        Ok(bytes) => zstd::decode_all(&bytes[..])
            .map_err(|e| CliError::file(&path, format!("corrupted log segment: {e}")))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let plain = uncompressed_segment_path(run_dir, iteration);
            match std::fs::read(&plain) {
                Ok(bytes) => return parse_segment(&plain, &bytes).map(|r| Some((plain, r))),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
                Err(e) => return Err(CliError::file(&plain, e)),
            }
        }
        Err(e) => return Err(CliError::file(&path, e)),
    };
    parse_segment(&path, &json).map(|r| Some((path, r)))
}

fn parse_segment(path: &Path, json: &[u8]) -> Result<Vec<LogRecord>, CliError> {
    serde_json::from_slice(json)
        .map_err(|e| CliError::file(path, format!("corrupted log segment: {e}")))
}

/// Reads the segments of iterations 0..iterations in order.
pub fn read_segments(run_dir: &Path, iterations: usize) -> Result<Vec<LogRecord>, CliError> {
    let mut all = Vec::new();
    for k in 0..iterations {
        let Some((_, records)) = read_segment(run_dir, k)? else {
            let path = segment_path(run_dir, k);
            return Err(CliError::file(&path, "missing log segment"));
        };
        all.extend(records);
    }
    Ok(all)
}

/// One log record with its message already encoded as JSON.
struct EncodedRecord {
    topic: String,
    schema: Schema,
    log_time_ns: u64,
    data: Vec<u8>,
}

/// A run's whole log with every message encoded once. Training rewrites `run.mcap` from it
/// after every iteration (so a killed run leaves a valid log of its complete iterations)
/// without re-reading or re-encoding the earlier iterations' segments.
#[derive(Default)]
pub struct McapLog {
    records: Vec<EncodedRecord>,
}

impl McapLog {
    /// The log of a run folder's first `iterations` iterations, from their segments.
    pub fn from_segments(run_dir: &Path, iterations: usize) -> Result<McapLog, CliError> {
        let mut log = McapLog::default();
        log.extend(&read_segments(run_dir, iterations)?)?;
        Ok(log)
    }

    /// Appends `records`, encoding their messages.
    pub fn extend(&mut self, records: &[LogRecord]) -> Result<(), CliError> {
        for record in records {
            let data =
                serde_json::to_vec(&record.message).map_err(CliError::json("a log message"))?;
            self.records.push(EncodedRecord {
                topic: record.topic.clone(),
                schema: record.schema,
                log_time_ns: record.log_time_ns,
                data,
            });
        }
        Ok(())
    }

    /// Writes the log as an MCAP file at `path` (atomically): one schema per message type
    /// used, one channel per topic in order of first use, JSON message encoding,
    /// zstd-compressed chunks.
    pub fn write(&self, path: &Path) -> Result<(), CliError> {
        let err = |e: mcap::McapError| CliError::file(path, format!("MCAP: {e}"));
        let mut buffer = std::io::Cursor::new(Vec::new());
        {
            let mut writer = mcap::WriteOptions::new()
                .profile("")
                .library("gps-cli")
                .create(&mut buffer)
                .map_err(err)?;
            let mut schema_ids = BTreeMap::new();
            for schema in Schema::ALL {
                if self.records.iter().any(|r| r.schema == schema) {
                    let id = writer
                        .add_schema(schema.name(), "jsonschema", schema.json_schema().as_bytes())
                        .map_err(err)?;
                    schema_ids.insert(schema, id);
                }
            }
            let mut channels: BTreeMap<&str, (u16, u32)> = BTreeMap::new();
            for record in &self.records {
                if !channels.contains_key(record.topic.as_str()) {
                    let id = writer
                        .add_channel(
                            schema_ids[&record.schema],
                            &record.topic,
                            "json",
                            &BTreeMap::new(),
                        )
                        .map_err(err)?;
                    channels.insert(&record.topic, (id, 0));
                }
                let entry = channels
                    .get_mut(record.topic.as_str())
                    .expect("channel added above");
                let header = mcap::records::MessageHeader {
                    channel_id: entry.0,
                    sequence: entry.1,
                    log_time: record.log_time_ns,
                    publish_time: record.log_time_ns,
                };
                writer
                    .write_to_known_channel(&header, &record.data)
                    .map_err(err)?;
                entry.1 += 1;
            }
            writer.finish().map_err(err)?;
        }
        write_atomic(path, &buffer.into_inner())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mcap_round_trips_through_the_reader() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        let records = vec![
            log_line(5, "hello".into()),
            log_line(7, "again".into()),
            LogRecord {
                topic: "/metrics".into(),
                schema: Schema::Metrics,
                log_time_ns: 6,
                message: serde_json::json!({"iteration": 0}),
            },
        ];
        let mut log = McapLog::default();
        log.extend(&records).unwrap();
        log.write(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let messages: Vec<_> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .collect();
        assert_eq!(messages.len(), 3);
        assert_eq!(messages[0].channel.topic, "/log");
        assert_eq!(
            messages[0].channel.schema.as_ref().unwrap().name,
            "foxglove.Log"
        );
        let body: serde_json::Value = serde_json::from_slice(&messages[1].data).unwrap();
        assert_eq!(body["message"], "again");
        assert_eq!(messages[1].sequence, 1);
    }

    #[test]
    fn segments_are_compressed_and_read_back_and_plain_ones_of_earlier_versions_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let records = vec![log_line(5, "hello".into()), log_line(7, "again".into())];
        let json = |r: &[LogRecord]| serde_json::to_value(r).unwrap();
        write_segment(dir.path(), 0, &records).unwrap();
        let written = std::fs::read(dir.path().join("log/iteration-0000.json.zst")).unwrap();
        assert_eq!(&written[..4], &[0x28, 0xb5, 0x2f, 0xfd], "a zstd frame");
        let (path, read) = read_segment(dir.path(), 0).unwrap().unwrap();
        assert!(path.ends_with("log/iteration-0000.json.zst"));
        assert_eq!(json(&read), json(&records));
        // An earlier version's plain segment.
        std::fs::write(
            dir.path().join("log/iteration-0001.json"),
            serde_json::to_vec(&records[..1]).unwrap(),
        )
        .unwrap();
        let (path, read) = read_segment(dir.path(), 1).unwrap().unwrap();
        assert!(path.ends_with("log/iteration-0001.json"));
        assert_eq!(json(&read), json(&records[..1]));
        assert!(read_segment(dir.path(), 2).unwrap().is_none());
        assert_eq!(read_segments(dir.path(), 2).unwrap().len(), 3);
        let missing = read_segments(dir.path(), 3).unwrap_err().to_string();
        assert!(missing.contains("iteration-0002.json.zst"), "{missing}");
        // A truncated segment is an error naming it.
        std::fs::write(
            dir.path().join("log/iteration-0000.json.zst"),
            &written[..written.len() / 2],
        )
        .unwrap();
        let error = read_segment(dir.path(), 0).unwrap_err().to_string();
        assert!(
            error.contains("iteration-0000.json.zst") && error.contains("corrupted log segment"),
            "{error}"
        );
    }
}
