//! The run log: JSON messages with JSON Schemas, written to `run.mcap` for any MCAP reader and
//! Foxglove.
//!
//! `run.mcap` is the log's only copy. Training rewrites it (atomically, zstd-compressed
//! chunks) after every iteration, before that iteration's checkpoint, so it always holds at
//! least the iterations of the newest checkpoint, and at most one more (a run killed between
//! the two). `--resume` reads its messages back ([`McapLog::resume`]), drops those of the
//! iterations after the checkpoint and goes on appending: a resumed run writes exactly the
//! log an uninterrupted one writes. Message times are simulated or iteration-based, never
//! wall-clock, so logs are deterministic, and iteration k's messages lie in
//! [k·(episode + 1 s), (k + 1)·(episode + 1 s)), which is how the iterations after a checkpoint
//! are found.
//!
//! Versions before this one also kept every iteration's messages a second time, as segment
//! files `log/iteration-NNNN.json.zst` (the records as one JSON array, zstd-compressed; before
//! that, `log/iteration-NNNN.json` uncompressed), and wrote `run.mcap` after the checkpoint.
//! Such a folder still resumes: its log is rebuilt from the segments, `run.mcap` written from
//! them, and `log/` removed ([`McapLog::resume`]).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::atomic::write_atomic;
use crate::error::{Because, Cause, RunError};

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

    /// The message type of a schema name ([`Schema::name`]).
    pub fn from_name(name: &str) -> Option<Schema> {
        Schema::ALL.into_iter().find(|s| s.name() == name)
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

/// The segment file of one iteration, as versions before this one wrote it.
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

/// Reads one iteration's segment (a run folder of an earlier version), from its compressed
/// file or else from the plain JSON; `None` if there is neither. Returns the file read with
/// the records.
pub fn read_segment(
    run_dir: &Path,
    iteration: usize,
) -> Result<Option<(PathBuf, Vec<LogRecord>)>, RunError> {
    let path = segment_path(run_dir, iteration);
    let json = match std::fs::read(&path) {
        Ok(bytes) => zstd::decode_all(&bytes[..])
            .map_err(|e| RunError::file_because(&path, "corrupted log segment", e))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let plain = uncompressed_segment_path(run_dir, iteration);
            match std::fs::read(&plain) {
                Ok(bytes) => return parse_segment(&plain, &bytes).map(|r| Some((plain, r))),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
                Err(e) => return Err(RunError::file(&plain, e)),
            }
        }
        Err(e) => return Err(RunError::file(&path, e)),
    };
    parse_segment(&path, &json).map(|r| Some((path, r)))
}

fn parse_segment(path: &Path, json: &[u8]) -> Result<Vec<LogRecord>, RunError> {
    serde_json::from_slice(json)
        .map_err(|e| RunError::file_because(path, "corrupted log segment", e))
}

/// Reads the segments of iterations 0..iterations in order.
pub fn read_segments(run_dir: &Path, iterations: usize) -> Result<Vec<LogRecord>, RunError> {
    let mut all = Vec::new();
    for k in 0..iterations {
        let Some((_, records)) = read_segment(run_dir, k)? else {
            let path = segment_path(run_dir, k);
            return Err(RunError::file(&path, "missing log segment"));
        };
        all.extend(records);
    }
    Ok(all)
}

/// The run log's file in a run folder.
pub fn mcap_path(run_dir: &Path) -> PathBuf {
    run_dir.join("run.mcap")
}

/// How hard `run.mcap`'s chunks are compressed. The whole file is rewritten after every
/// iteration, so the writes during a run use zstd's fast default; the run's last iteration
/// writes the file that stays at level 9: about 11% smaller, at about a fifth of the speed,
/// paid once per run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// zstd level 3, after every iteration but the last.
    DuringRun,
    /// zstd level 9, after the last iteration.
    Final,
}

impl Level {
    fn zstd(self) -> u32 {
        match self {
            Level::DuringRun => 3,
            Level::Final => 9,
        }
    }
}

/// One log record with its message already encoded as JSON.
#[derive(Debug)]
struct EncodedRecord {
    topic: String,
    schema: Schema,
    log_time_ns: u64,
    data: Vec<u8>,
}

/// A run's whole log with every message encoded once. Training rewrites `run.mcap` from it
/// after every iteration (so a killed run leaves a valid log of its complete iterations)
/// without re-reading or re-encoding the earlier iterations' segments.
#[derive(Debug, Default)]
pub struct McapLog {
    records: Vec<EncodedRecord>,
}

/// The largest uncompressed chunk [`check_chunks`] accepts (this module writes chunks of a
/// few megabytes).
const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// Proves every chunk of the MCAP file `bytes` intact before its messages are read: zstd or
/// uncompressed, a claimed uncompressed size of at most [`MAX_CHUNK_BYTES`], data that
/// decompresses to exactly that size, and the CRC-32 of the result equal to the one the chunk
/// records. The mcap crate's message reader trusts the record lengths inside a decompressed
/// chunk, so a flipped byte that zstd does not catch can make it reserve exabytes and abort
/// the process; checked first, a corrupted chunk is an error instead.
fn check_chunks(bytes: &[u8]) -> Result<(), Cause> {
    let reader =
        mcap::read::LinearReader::new(bytes).map_err(|e| Because::aside("not an MCAP file", e))?;
    for (k, record) in reader.enumerate() {
        let record = record.map_err(|e| Because::new("MCAP", e))?;
        let mcap::records::Record::Chunk { header, data } = record else {
            continue;
        };
        let size = usize::try_from(header.uncompressed_size)
            .ok()
            .filter(|_| header.uncompressed_size <= MAX_CHUNK_BYTES)
            .ok_or_else(|| {
                format!(
                    "record {k}: a chunk of {} bytes uncompressed, expected at most {MAX_CHUNK_BYTES}",
                    header.uncompressed_size
                )
            })?;
        let raw = match header.compression.as_str() {
            "zstd" => zstd::bulk::decompress(&data, size).map_err(|e| {
                Because::aside(format!("record {k}: the chunk does not decompress"), e)
            })?,
            "" => data.into_owned(),
            other => {
                return Err(format!(
                    "record {k}: a chunk compressed with `{other}`, expected zstd or none"
                )
                .into())
            }
        };
        if raw.len() != size || crc32fast::hash(&raw) != header.uncompressed_crc {
            return Err(format!(
                "record {k}: chunk CRC failed (expected {:08X} over {size} bytes, got {:08X} over {})",
                header.uncompressed_crc,
                crc32fast::hash(&raw),
                raw.len()
            )
            .into());
        }
    }
    Ok(())
}

impl McapLog {
    /// Every message of an MCAP file this module wrote ([`McapLog::write`]), in file order.
    /// The file must be complete (its end magic) with intact chunks (their CRCs); anything
    /// else, or a message on a schema this version does not know, is an error naming the file.
    pub fn read(path: &Path) -> Result<McapLog, RunError> {
        let bytes = std::fs::read(path).map_err(|e| RunError::file(path, e))?;
        let corrupted = |what: Cause| RunError::file_because(path, "corrupted run log", what);
        check_chunks(&bytes).map_err(corrupted)?;
        let stream = mcap::MessageStream::new_with_options(
            &bytes,
            mcap::read::Options::ValidateChunkCrcs.into(),
        )
        .map_err(|e| corrupted(Because::aside("not an MCAP file", e).into()))?;
        let mut log = McapLog::default();
        for message in stream {
            let message = message.map_err(|e| corrupted(Because::new("MCAP", e).into()))?;
            let name = message.channel.schema.as_ref().map(|s| s.name.as_str());
            let schema = name.and_then(Schema::from_name).ok_or_else(|| {
                corrupted(
                    format!(
                        "topic {}: expected a schema of gps-cli's ({}), got {}",
                        message.channel.topic,
                        Schema::ALL.map(Schema::name).join(", "),
                        name.unwrap_or("none")
                    )
                    .into(),
                )
            })?;
            log.records.push(EncodedRecord {
                topic: message.channel.topic.clone(),
                schema,
                log_time_ns: message.log_time,
                data: message.data.into_owned(),
            });
        }
        Ok(log)
    }

    /// The log a resumed run continues: that of the first `completed` iterations of the run
    /// in `run_dir`, whose iteration `completed` would start at `end_ns`.
    ///
    /// From `run.mcap`, without its messages at or after `end_ns` (the iteration a run killed
    /// before its checkpoint had logged). A folder of an earlier version (module doc), which
    /// has `log/iteration-0000.json.zst` (or `.json`), is read from its segments instead;
    /// `run.mcap` is then rewritten from them and `log/` removed, so that the folder is one of
    /// this version. With no iteration completed the log is empty whatever is on disk.
    ///
    /// Errors name the file: a missing, truncated or corrupted `run.mcap`, or one holding
    /// fewer iterations than the checkpoint.
    pub fn resume(run_dir: &Path, completed: usize, end_ns: u64) -> Result<McapLog, RunError> {
        if completed == 0 {
            return Ok(McapLog::default());
        }
        let path = mcap_path(run_dir);
        if segment_path(run_dir, 0).exists() || uncompressed_segment_path(run_dir, 0).exists() {
            let mut log = McapLog::default();
            log.extend(&read_segments(run_dir, completed)?)?;
            log.write(&path, Level::DuringRun)?;
            let segments = run_dir.join("log");
            std::fs::remove_dir_all(&segments).map_err(|e| {
                RunError::file_because(&segments, "cannot remove the folded-in log segments", e)
            })?;
            return Ok(log);
        }
        if !path.exists() {
            return Err(RunError::file(
                &path,
                format!("cannot resume: the file is missing (the log of {completed} iterations)"),
            ));
        }
        let mut log = McapLog::read(&path)?;
        log.records.retain(|r| r.log_time_ns < end_ns);
        let held = log.iterations();
        if held != completed {
            return Err(RunError::file(
                &path,
                format!(
                    "cannot resume: expected the log of the checkpoint's {completed} iterations, \
                     the file holds {held} (train again with --force)"
                ),
            ));
        }
        Ok(log)
    }

    /// The number of iterations logged (of `/metrics` messages).
    pub fn iterations(&self) -> usize {
        self.records
            .iter()
            .filter(|r| r.topic == "/metrics")
            .count()
    }

    /// Every message as (topic, log time, JSON bytes), in order.
    pub fn messages(&self) -> impl Iterator<Item = (&str, u64, &[u8])> {
        self.records
            .iter()
            .map(|r| (r.topic.as_str(), r.log_time_ns, r.data.as_slice()))
    }

    /// Appends `records`, encoding their messages.
    pub fn extend(&mut self, records: &[LogRecord]) -> Result<(), RunError> {
        for record in records {
            let data =
                serde_json::to_vec(&record.message).map_err(RunError::json("a log message"))?;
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
    /// zstd-compressed chunks at `level` ([`Level`]).
    pub fn write(&self, path: &Path, level: Level) -> Result<(), RunError> {
        let err = |e: mcap::McapError| RunError::file_because(path, "MCAP", e);
        let mut buffer = std::io::Cursor::new(Vec::new());
        {
            let mut writer = mcap::WriteOptions::new()
                .profile("")
                .library("gps-cli")
                .compression_level(level.zstd())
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
        log.write(&path, Level::Final).unwrap();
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

    /// Writes a segment as versions before this one did (zstd level 3 of the records' JSON).
    fn write_segment_of_an_earlier_version(
        run_dir: &Path,
        iteration: usize,
        records: &[LogRecord],
    ) {
        std::fs::create_dir_all(run_dir.join("log")).unwrap();
        let json = serde_json::to_vec(records).unwrap();
        let bytes = zstd::encode_all(&json[..], 3).unwrap();
        std::fs::write(segment_path(run_dir, iteration), bytes).unwrap();
    }

    /// The records of `iterations` iterations 10 ns apart: per iteration a /metrics message
    /// at its start, then a log line at +3 and a sample message at +5.
    fn iterations(iterations: usize) -> Vec<LogRecord> {
        (0..iterations as u64)
            .flat_map(|k| {
                let start = 10 * k;
                [
                    LogRecord {
                        topic: "/metrics".into(),
                        schema: Schema::Metrics,
                        log_time_ns: start,
                        message: serde_json::json!({"iteration": k}),
                    },
                    log_line(start + 3, format!("iteration {k}")),
                    LogRecord {
                        topic: "/samples/a".into(),
                        schema: Schema::SampleTrajectory,
                        log_time_ns: start + 5,
                        message: serde_json::json!({"x": [0.1, 2.5e-7]}),
                    },
                ]
            })
            .collect()
    }

    fn log_of(records: &[LogRecord]) -> McapLog {
        let mut log = McapLog::default();
        log.extend(records).unwrap();
        log
    }

    fn mcap_bytes(log: &McapLog) -> Vec<u8> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        log.write(&path, Level::DuringRun).unwrap();
        std::fs::read(path).unwrap()
    }

    /// A flipped bit anywhere in a chunk's records is an error naming the file, never a panic
    /// or an abort (the reader would otherwise trust a garbled record length inside the chunk).
    #[test]
    fn a_flipped_bit_anywhere_in_a_chunks_records_is_refused() {
        let bytes = mcap_bytes(&log_of(&iterations(2)));
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let chunk = &summary.chunk_indexes[0];
        // The chunk's compressed records: after its opcode, length, start and end times,
        // uncompressed size and CRC, compression name ("zstd") and records length (the times
        // are not covered by the CRC; they do not change a message).
        let header = 1 + 8 + 8 + 8 + 8 + 4 + 4 + "zstd".len() + 8;
        let (start, end) = (
            chunk.chunk_start_offset as usize + header,
            (chunk.chunk_start_offset + chunk.chunk_length) as usize,
        );
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        let step = ((end - start) / 400).max(1);
        for at in (start..end).step_by(step) {
            let mut b = bytes.clone();
            b[at] ^= 1 << (at % 8);
            std::fs::write(&path, &b).unwrap();
            let err = McapLog::read(&path).map(|_| ()).unwrap_err().to_string();
            assert!(
                err.contains("run.mcap") && err.contains("corrupted run log"),
                "byte {at}: {err}"
            );
        }
    }

    #[test]
    fn a_written_log_reads_back_as_the_same_messages_and_rewrites_to_the_same_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = mcap_path(dir.path());
        let log = log_of(&iterations(3));
        log.write(&path, Level::DuringRun).unwrap();
        let back = McapLog::read(&path).unwrap();
        assert_eq!(
            back.messages().collect::<Vec<_>>(),
            log.messages().collect::<Vec<_>>()
        );
        assert_eq!(back.iterations(), 3);
        assert_eq!(mcap_bytes(&back), std::fs::read(&path).unwrap());
    }

    #[test]
    fn resume_keeps_the_checkpoints_iterations_and_refuses_a_log_that_lacks_some() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path();
        // Nothing completed: an empty log, whatever the folder holds.
        assert_eq!(McapLog::resume(run, 0, 0).unwrap().iterations(), 0);
        // Killed after logging iteration 2 but before its checkpoint: 2 completed.
        log_of(&iterations(3))
            .write(&mcap_path(run), Level::DuringRun)
            .unwrap();
        let resumed = McapLog::resume(run, 2, 20).unwrap();
        assert_eq!(mcap_bytes(&resumed), mcap_bytes(&log_of(&iterations(2))));
        assert_eq!(McapLog::resume(run, 3, 30).unwrap().iterations(), 3);
        // A log with fewer iterations than the checkpoint.
        let error = McapLog::resume(run, 4, 40).unwrap_err().to_string();
        assert!(
            error.contains("run.mcap") && error.contains("4 iterations, the file holds 3"),
            "{error}"
        );
        // Truncated, altered in a chunk, or missing: errors naming the file.
        let bytes = std::fs::read(mcap_path(run)).unwrap();
        std::fs::write(mcap_path(run), &bytes[..bytes.len() - 10]).unwrap();
        let error = McapLog::resume(run, 2, 20).unwrap_err().to_string();
        assert!(
            error.contains("run.mcap") && error.contains("corrupted run log"),
            "{error}"
        );
        let mut altered = bytes.clone();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let chunk = &summary.chunk_indexes[0];
        altered[(chunk.chunk_start_offset + chunk.chunk_length / 2) as usize] ^= 0x55;
        std::fs::write(mcap_path(run), &altered).unwrap();
        let error = McapLog::resume(run, 2, 20).unwrap_err().to_string();
        assert!(error.contains("corrupted run log"), "{error}");
        std::fs::remove_file(mcap_path(run)).unwrap();
        let error = McapLog::resume(run, 2, 20).unwrap_err().to_string();
        assert!(
            error.contains("run.mcap") && error.contains("missing"),
            "{error}"
        );
    }

    #[test]
    fn a_folder_of_an_earlier_version_resumes_from_its_segments_which_are_then_removed() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path();
        let records = iterations(3);
        for k in 0..3 {
            write_segment_of_an_earlier_version(run, k, &records[3 * k..3 * k + 3]);
        }
        // The earlier version's run.mcap, one iteration behind (killed after the checkpoint).
        log_of(&records[..6])
            .write(&mcap_path(run), Level::DuringRun)
            .unwrap();
        let resumed = McapLog::resume(run, 3, 30).unwrap();
        assert_eq!(mcap_bytes(&resumed), mcap_bytes(&log_of(&records)));
        assert_eq!(
            std::fs::read(mcap_path(run)).unwrap(),
            mcap_bytes(&log_of(&records)),
            "run.mcap rewritten from the segments"
        );
        assert!(!run.join("log").exists(), "log/ removed");
        // The folder is now one of this version.
        assert_eq!(McapLog::resume(run, 3, 30).unwrap().iterations(), 3);
    }

    #[test]
    fn segments_of_earlier_versions_are_read_compressed_or_plain() {
        let dir = tempfile::tempdir().unwrap();
        let records = vec![log_line(5, "hello".into()), log_line(7, "again".into())];
        let json = |r: &[LogRecord]| serde_json::to_value(r).unwrap();
        write_segment_of_an_earlier_version(dir.path(), 0, &records);
        let written = std::fs::read(dir.path().join("log/iteration-0000.json.zst")).unwrap();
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
