//! One evaluation rollout as a self-contained HTML page (`eval --trace`'s
//! `traces/<placement>_<sample>.html`): it plays the 3D scene (the hand's segments, the
//! object, its markers, and the demonstrations' markers as translucent ghosts) with
//! play/pause, a time slider and a drag-to-rotate camera, and plots the chamber pressures
//! over time with a cursor at the current time.
//!
//! The page draws on plain `<canvas>` 2D with a small orthographic projection in inline
//! JavaScript (`trace_page.html`), no library: it must open from the file in any browser,
//! offline, so nothing may come from a CDN or a server; a vendored 3D library would add
//! hundreds of kilobytes of third-party code to the repository and to every page for a scene
//! of a few dozen capsules and boxes, whose orthographic outlines are exact and short to draw
//! (a capsule is a round-capped line, a cylinder the convex hull of its rims, a box its
//! front faces).
//!
//! The rollout's data is embedded as JSON in a `<script type="application/json">` element,
//! with every `<` written as `\u003c` (stricter than escaping `</`: no string in the data can
//! close the element or open a comment). The page sets `document.body.dataset.ready = "1"`
//! once the first frame is drawn and collects script errors in `document.body.dataset.errors`
//! (for the end-to-end test in a headless browser).

use serde::Serialize;

use crate::error::EvalError;
use crate::report::RolloutTrace;
use hand_sim::{BodyRole, BodyShape, RecordedFrame, RolloutRecording};

/// The page's template: `__TITLE__` and `__DATA__` are replaced.
const TEMPLATE: &str = include_str!("trace_page.html");

/// What one page shows: a rollout of `method` on `task`, and the demonstrations to ghost.
pub struct Page<'a> {
    pub task: &'a str,
    pub method: &'a str,
    pub trace: &'a RolloutTrace,
    pub recording: &'a RolloutRecording,
    pub ghosts: &'a [lfd_core::Demo],
}

/// The JSON the page's script reads.
#[derive(Serialize)]
struct PageData<'a> {
    title: &'a str,
    simulator_measures: &'a hand_sim::Measures,
    chamber_names: &'a [String],
    marker_names: &'a [String],
    bodies: Vec<BodyData<'a>>,
    frames: &'a [RecordedFrame],
    ghosts: Vec<GhostData<'a>>,
}

/// A body to draw: its name, what it is (hand-sim's role, `hand`, `object` or `fixture`,
/// which the page colours, and frames and outlines a fixture by) and its shape.
#[derive(Serialize)]
struct BodyData<'a> {
    name: &'a str,
    role: BodyRole,
    shape: &'a BodyShape,
}

/// A ghosted demonstration: its name and its markers' positions per step (m, task frame).
#[derive(Serialize)]
struct GhostData<'a> {
    name: &'a str,
    positions: &'a [Vec<[f64; 3]>],
}

/// `text` with the characters that are special in HTML text and attributes escaped.
fn escape_html(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The page of one rollout, as a complete HTML document.
pub fn render(page: &Page) -> Result<String, EvalError> {
    let trace = page.trace;
    let title = format!(
        "{} on {}: {} sample {} (seed {})",
        page.method, page.task, trace.placement, trace.sample, trace.seed
    );
    let data = PageData {
        title: &title,
        simulator_measures: &trace.simulator_measures,
        chamber_names: &trace.chamber_names,
        marker_names: &trace.marker_names,
        bodies: page
            .recording
            .bodies
            .iter()
            .map(|b| BodyData {
                name: &b.name,
                role: b.role,
                shape: &b.shape,
            })
            .collect(),
        frames: &page.recording.frames,
        ghosts: page
            .ghosts
            .iter()
            .map(|d| GhostData {
                name: &d.name,
                positions: &d.positions,
            })
            .collect(),
    };
    let json = serde_json::to_string(&data)
        .map_err(|source| EvalError::TracePage {
            title: title.clone(),
            source,
        })?
        .replace('<', "\\u003c");
    Ok(TEMPLATE
        .replacen("__TITLE__", &escape_html(&title), 1)
        .replacen("__DATA__", &json, 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_data_cannot_close_its_script_element() {
        let trace = RolloutTrace {
            placement: "a</script><!--".into(),
            sample: 0,
            seed: 1,
            simulator_measures: hand_sim::Measures::new(),
            chamber_names: vec![],
            marker_names: vec![],
            steps: vec![],
            recording: None,
        };
        let recording = RolloutRecording {
            task: "valve".into(),
            condition: "a".into(),
            seed: 1,
            bodies: vec![],
            frames: vec![],
        };
        let html = render(&Page {
            task: "valve",
            method: "m",
            trace: &trace,
            recording: &recording,
            ghosts: &[],
        })
        .unwrap();
        assert_eq!(
            html.matches("</script>").count(),
            TEMPLATE.matches("</script>").count()
        );
        assert!(!html.contains("<!--"));
        assert!(
            html.contains("a&lt;/script&gt;&lt;!--"),
            "the title is escaped"
        );
    }
}
