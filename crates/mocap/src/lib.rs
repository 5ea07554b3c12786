//! mocap: motion-capture recordings in, object-centric demonstrations out.
//!
//! - [`c3d`]: a C3D reader that never panics (Intel, DEC and MIPS processors, VAX floats,
//!   integer and float data, invalid flags in the 4th word, NaN samples).
//! - [`csv`]: OptiTrack Motive marker CSV and a plain `time,<m>_x,<m>_y,<m>_z` CSV, and the
//!   plain CSV writer.
//! - [`recording`]: [`Recording`], the format-independent marker samples.
//! - [`mod@import`]: the import pipeline from a recording to an [`lfd_core::Demo`].
//! - [`demo_io`]: reading and atomically writing demonstration JSON files.

pub mod c3d;
pub mod c3d_frames;
pub mod csv;
pub mod demo_io;
pub mod error;
pub mod frame;
pub mod import;
pub mod recording;
pub mod units;

pub use demo_io::{read_demo, write_demo_atomic, write_demo_csv};
pub use error::ImportError;
pub use frame::FrameSpec;
pub use import::{
    central_difference_velocities, import, import_recording, list, FilledGap, GapLimit,
    ImportConfig, ImportSummary, MarkerSummary, RecordingInfo, TrackingStd, TrimConfig,
};
pub use recording::{read_recording, Recording, SourceFormat};
pub use units::LengthUnit;
