//! How many frames a C3D file holds, and from which frame it counts, when its sources
//! disagree.
//!
//! A C3D file states its frames in up to three places: the header's first and last frame
//! (16-bit words, so at most 65535), the `POINT:FRAMES` parameter (16-bit too, or a float in
//! some writers), and, for recordings past 65535 frames, `TRIAL:ACTUAL_START_FIELD` and
//! `TRIAL:ACTUAL_END_FIELD` (two 16-bit words each, low word first). ezc3d, the reader
//! biomechanics labs rely on, takes `POINT:FRAMES` whenever it is not zero and keeps the
//! header's first frame; this resolution does the same, and uses the TRIAL fields where
//! `POINT:FRAMES` cannot hold the count (absent, 0, or the 65535 that 16-bit writers saturate
//! at).
//!
//! The data section's length is the last check ([`ResolvedFrames::fit_to_data`]). Exports of
//! some vendors state more frames than they hold: an NDI Optotrak export states frames 1 to
//! 1149 in its header and in `POINT:FRAMES`, and its data section holds 29 whole frames that
//! end exactly at the end of the file. ezc3d reads the frames a file holds; so does this
//! reader, with a warning, when the data ends on a frame boundary. Data that ends inside a
//! frame was cut off, and the file is refused as truncated.

/// The frame statements of one file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameSources {
    /// The header's first and last frame (words 4 and 5), as stored (1-based).
    pub header_first: u64,
    pub header_last: u64,
    /// `POINT:FRAMES`, if present.
    pub point_frames: Option<u64>,
    /// `TRIAL:ACTUAL_START_FIELD` and `TRIAL:ACTUAL_END_FIELD`, if both are present.
    pub trial: Option<(u64, u64)>,
}

/// Which statement the frame count was taken from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameSource {
    Header,
    PointFrames,
    Trial,
}

/// The resolved frames, with a warning for every statement that disagrees with them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ResolvedFrames {
    pub first_frame: u64,
    pub frames: usize,
    pub source: FrameSource,
    pub warnings: Vec<String>,
}

/// The largest count a 16-bit `POINT:FRAMES` holds; writers store it for any longer recording.
const SATURATED: u64 = 0xffff;

impl FrameSources {
    /// The header's count, last − first + 1 (0 when last < first).
    fn header_count(&self) -> u64 {
        if self.header_last >= self.header_first {
            self.header_last - self.header_first + 1
        } else {
            0
        }
    }

    fn trial_count(&self) -> Option<u64> {
        self.trial.filter(|(s, e)| e >= s).map(|(s, e)| e - s + 1)
    }

    /// The frames as ezc3d resolves them (module docs); 0 frames when no statement gives a
    /// count.
    pub fn resolve(&self) -> ResolvedFrames {
        let point = self.point_frames.filter(|&p| p > 0);
        let (first_frame, count, source) = match (point, self.trial_count()) {
            (Some(p), Some(t)) if p == SATURATED && t > p => {
                (self.trial_start(), t, FrameSource::Trial)
            }
            (Some(p), _) => (self.header_first, p, FrameSource::PointFrames),
            (None, Some(t)) => (self.trial_start(), t, FrameSource::Trial),
            (None, None) => (self.header_first, self.header_count(), FrameSource::Header),
        };
        let mut warnings = Vec::new();
        let used = describe(source);
        let header = self.header_count();
        if source != FrameSource::Header
            && header != count
            && !(header == SATURATED && count > header)
        {
            warnings.push(format!(
                "the header's frame range ({} to {}: {header} frames) disagrees with {used} ({count} frames); using {used}, as ezc3d does",
                self.header_first, self.header_last
            ));
        }
        if let (Some(p), FrameSource::Trial) = (point, source) {
            if p != SATURATED {
                warnings.push(format!(
                    "POINT:FRAMES ({p}) disagrees with {used} ({count} frames); using {used}"
                ));
            }
        }
        if let (Some(t), FrameSource::PointFrames) = (self.trial_count(), source) {
            if t != count {
                warnings.push(format!(
                    "TRIAL:ACTUAL_START_FIELD/ACTUAL_END_FIELD ({t} frames) disagree with {used} ({count} frames); using {used}, as ezc3d does"
                ));
            }
        }
        ResolvedFrames {
            first_frame,
            frames: count as usize,
            source,
            warnings,
        }
    }

    fn trial_start(&self) -> u64 {
        self.trial.map_or(self.header_first, |(s, _)| s)
    }
}

impl ResolvedFrames {
    /// The frames checked against a data section of `data_bytes` bytes (from its start to the
    /// end of the file) with `frame_bytes` bytes per frame: as resolved when they fit; the
    /// whole frames held, with a warning naming both counts, when fewer are there and the data
    /// ends on a frame boundary; `None` (truncated) when it ends inside a frame.
    pub fn fit_to_data(mut self, frame_bytes: usize, data_bytes: usize) -> Option<ResolvedFrames> {
        let stated = self.frames;
        if frame_bytes == 0
            || stated
                .checked_mul(frame_bytes)
                .is_some_and(|n| n <= data_bytes)
        {
            return Some(self);
        }
        if !data_bytes.is_multiple_of(frame_bytes) {
            return None;
        }
        self.frames = data_bytes / frame_bytes;
        self.warnings.push(format!(
            "{} states {stated} frames, but the data section holds {} whole frames and ends with the file; using {}, as ezc3d does",
            describe(self.source),
            self.frames,
            self.frames
        ));
        Some(self)
    }
}

fn describe(source: FrameSource) -> &'static str {
    match source {
        FrameSource::Header => "the header",
        FrameSource::PointFrames => "POINT:FRAMES",
        FrameSource::Trial => "TRIAL:ACTUAL_START_FIELD/ACTUAL_END_FIELD",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sources(
        first: u64,
        last: u64,
        point: Option<u64>,
        trial: Option<(u64, u64)>,
    ) -> FrameSources {
        FrameSources {
            header_first: first,
            header_last: last,
            point_frames: point,
            trial,
        }
    }

    #[test]
    fn agreeing_sources_give_their_count_without_a_warning() {
        let r = sources(45, 1250, Some(1206), Some((45, 1250))).resolve();
        assert_eq!(
            (r.first_frame, r.frames, r.source),
            (45, 1206, FrameSource::PointFrames)
        );
        assert!(r.warnings.is_empty(), "{:?}", r.warnings);
        let r = sources(1, 10, None, None).resolve();
        assert_eq!((r.frames, r.source), (10, FrameSource::Header));
        assert!(r.warnings.is_empty());
    }

    #[test]
    fn point_frames_wins_over_the_header_with_a_warning_naming_both() {
        // The NDI Optotrak export: header 1..1149, POINT:FRAMES 29.
        let r = sources(1, 1149, Some(29), None).resolve();
        assert_eq!(
            (r.first_frame, r.frames, r.source),
            (1, 29, FrameSource::PointFrames)
        );
        assert_eq!(r.warnings.len(), 1);
        let w = &r.warnings[0];
        assert!(
            w.contains("1 to 1149: 1149 frames") && w.contains("POINT:FRAMES (29 frames)"),
            "{w}"
        );
        assert!(w.contains("using POINT:FRAMES"), "{w}");
    }

    #[test]
    fn fewer_whole_frames_than_stated_are_read_with_a_warning_a_partial_one_is_truncated() {
        // The NDI export: 1149 frames stated, 29 frames of 864 bytes held.
        let r = sources(1, 1149, Some(1149), None).resolve();
        let fitted = r.clone().fit_to_data(864, 29 * 864).expect("whole frames");
        assert_eq!(fitted.frames, 29);
        let w = fitted.warnings.join(" ");
        assert!(
            w.contains("states 1149 frames") && w.contains("holds 29 whole frames"),
            "{w}"
        );
        assert_eq!(
            r.clone().fit_to_data(864, 29 * 864 + 100),
            None,
            "cut inside a frame"
        );
        let enough = r.fit_to_data(864, 1149 * 864 + 512).unwrap();
        assert_eq!(
            (enough.frames, enough.warnings.len()),
            (1149, 0),
            "padding is fine"
        );
    }

    #[test]
    fn zero_point_frames_falls_back_to_the_header() {
        let r = sources(1, 100, Some(0), None).resolve();
        assert_eq!((r.frames, r.source), (100, FrameSource::Header));
    }

    #[test]
    fn long_recordings_take_the_trial_fields_past_a_saturated_point_frames() {
        let r = sources(1, 65535, Some(65535), Some((1, 100_000))).resolve();
        assert_eq!(
            (r.first_frame, r.frames, r.source),
            (1, 100_000, FrameSource::Trial)
        );
        assert!(
            r.warnings.is_empty(),
            "saturated words are not disagreements: {:?}",
            r.warnings
        );
        let r = sources(1, 10, None, Some((5, 14))).resolve();
        assert_eq!(
            (r.first_frame, r.frames, r.source),
            (5, 10, FrameSource::Trial)
        );
    }
}
