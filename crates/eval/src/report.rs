//! The evaluation's reports, the types every other module of the crate reads: per sample the
//! measures (and, when kept, the rollout's [`RolloutTrace`]), per placement their mean and
//! spread, per method and task the whole [`EvalReport`] (`report.json`). The `eval` module
//! makes them; the trace pages, the generalization curve and the claims read them, so they
//! live here rather than in `eval`, which draws those pages and curves: no module cycle.

use hand_sim::Measures;
use lfd_core::{Environment, Split};
use serde::{Deserialize, Serialize};

use crate::method::Method;

/// One evaluation rollout: its seed and the task's reported measures of its final state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleReport {
    pub seed: u64,
    pub measures: Measures,
    /// The rollout's trace, when the evaluation keeps them; never part of the report JSON.
    #[serde(skip)]
    pub trace: Option<RolloutTrace>,
}

/// What one evaluation rollout did, step by step, as `eval --trace` writes it to
/// `traces/<placement>_<sample>.json`: per control step the observed pressures and marker
/// positions the policy acted on (with sensor noise) and the action it sent, and the
/// simulator's own measures of the true final state (the valve's `rotation_deg` signed,
/// anticlockwise from above positive; the abacus beads' displacements signed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RolloutTrace {
    pub placement: String,
    pub sample: usize,
    pub seed: u64,
    pub simulator_measures: Measures,
    pub chamber_names: Vec<String>,
    pub marker_names: Vec<String>,
    pub steps: Vec<TraceStep>,
    /// The simulator's recording of the rollout (every body's pose, the true pressures and
    /// markers per frame) that the trace's HTML page plays; never part of the JSON trace.
    #[serde(skip)]
    pub recording: Option<hand_sim::RolloutRecording>,
}

/// One control step of a [`RolloutTrace`]: the observation at its start and the action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceStep {
    /// Valve commands per chamber.
    pub action: Vec<f64>,
    /// Observed gauge pressures (kPa) per chamber.
    pub pressures_kpa: Vec<f64>,
    /// Observed marker positions (m, task frame), one triple per marker.
    pub markers_m: Vec<[f64; 3]>,
}

impl RolloutTrace {
    pub(crate) fn new(
        scene: &hand_sim::Scene,
        condition: usize,
        sample_index: usize,
        sample: &lfd_core::Sample,
        simulator_measures: &hand_sim::Measures,
        recording: hand_sim::RolloutRecording,
    ) -> RolloutTrace {
        let layout = scene.layout();
        let block = |kind| layout.block(kind).unwrap_or(0..0);
        let (pressures, markers) = (
            block(lfd_core::BlockKind::Pressures),
            block(lfd_core::BlockKind::MarkerPositions),
        );
        let steps = (0..sample.horizon())
            .map(|t| {
                let state = sample.state(t);
                TraceStep {
                    action: sample.action(t).to_vec(),
                    pressures_kpa: state[pressures.clone()]
                        .iter()
                        .map(|p| p * hand_sim::scene::PRESSURE_UNIT_KPA)
                        .collect(),
                    markers_m: state[markers.clone()]
                        .chunks(3)
                        .map(|c| [c[0], c[1], c[2]])
                        .collect(),
                }
            })
            .collect();
        RolloutTrace {
            placement: scene.conditions()[condition].name.clone(),
            sample: sample_index,
            seed: sample.seed,
            simulator_measures: simulator_measures.clone(),
            chamber_names: hand_sim::CHAMBER_NAMES
                .iter()
                .map(|n| n.to_string())
                .collect(),
            marker_names: hand_sim::objects::marker_names(scene.task())
                .into_iter()
                .map(String::from)
                .collect(),
            steps,
            recording: Some(recording),
        }
    }
}

/// One placement's samples, in sample order, with each measure's mean and population
/// standard deviation over them ([`mean_std`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlacementReport {
    pub name: String,
    pub split: Split,
    pub samples: Vec<SampleReport>,
    pub mean: Measures,
    pub std: Measures,
}

/// The report of one method on one task (the JSON form scripts rely on).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    pub task: hand_sim::Task,
    pub method: Method,
    pub run: String,
    pub placements: Vec<PlacementReport>,
}

/// The reported measures from the simulator's: valve `rotation_deg` and the abacus beads'
/// displacements as absolute values; the bottle's `success` and `height_m` as they are.
pub(crate) fn reported_measures(task: hand_sim::Task, raw: &hand_sim::Measures) -> Measures {
    hand_sim::Measure::of(task)
        .iter()
        .filter_map(|&k| {
            raw.get(&k).map(|v| {
                let v = if matches!(task, hand_sim::Task::Bottle) {
                    *v
                } else {
                    v.abs()
                };
                (k, v)
            })
        })
        .collect()
}

/// Per measure, the mean and the population standard deviation (divisor n) over the samples.
pub fn mean_std(samples: &[SampleReport]) -> (Measures, Measures) {
    let mut mean = Measures::new();
    let mut std = Measures::new();
    let Some(first) = samples.first() else {
        return (mean, std);
    };
    let n = samples.len() as f64;
    for key in first.measures.keys() {
        let m = samples.iter().map(|s| s.measures[key]).sum::<f64>() / n;
        let v = samples
            .iter()
            .map(|s| (s.measures[key] - m).powi(2))
            .sum::<f64>()
            / n;
        mean.insert(*key, m);
        std.insert(*key, v.sqrt());
    }
    (mean, std)
}
