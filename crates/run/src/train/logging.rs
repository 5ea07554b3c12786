//! The log records of one iteration (metrics, correspondence weights, sample trajectories, a
//! Foxglove 3D scene of one sample per condition, a log line) and its one-line summary.
//!
//! Times: iteration k occupies [k·(episode + 1 s), k·(episode + 1 s) + episode) of simulated
//! time; rollout messages are stamped with their simulated time within it.
//!
//! The rollout messages (`/samples/<c>`, `/scene/<c>`: most of the log) carry their numbers
//! at f32 precision, the simulator's own (rapier steps in f32): each is written as the
//! shortest decimal that reads back as the same f32 ([`f32_precision`]), at most 9
//! significant digits instead of f64's 17. For a pose the simulator computed this loses
//! nothing; elsewhere it is a relative change below 6·10⁻⁸. It makes the compressed log about
//! 40% smaller. The metrics and correspondence weights keep f64's full precision (the plots
//! and `summary.json` agree with them exactly); the exact samples are in the checkpoint's
//! priors.

use hand_sim::{BodyRole, BodyShape, RolloutRecording};
use lfd_core::{BlockKind, Environment};
use serde::Serialize;
use serde_json::{json, Value};

use gps::{Timings, UpdateRejection};
use hand_sim::{EpisodeReport, Measures, Scene};

use super::state::TrainState;
use crate::iteration_log::{ConditionMetrics, Correspondence, IterationMetrics};
use crate::runlog::{log_line, timestamp, LogRecord, Schema};

const NS: f64 = 1e9;

/// `x` rounded to f32 precision, as the f64 nearest the shortest decimal of `x as f32`, so
/// that JSON prints that decimal (serde_json prints an f64's shortest round-trip decimal).
/// A value outside f32's range is kept as it is.
fn f32_precision(x: f64) -> f64 {
    let single = x as f32;
    if !single.is_finite() {
        return x;
    }
    single.to_string().parse().unwrap_or(x)
}

/// [`f32_precision`] of every number.
fn f32_precision_all(values: &[f64]) -> Vec<f64> {
    values.iter().map(|&x| f32_precision(x)).collect()
}

/// What one iteration on the simulated hand produced.
pub type IterationOutcome = gps::IterationOutcome<EpisodeReport>;

/// When iteration `k`'s messages start: k·(episode + 1 s), in nanoseconds.
pub(super) fn iteration_start_ns(scene: &Scene, k: usize) -> u64 {
    let episode = scene.horizon() as f64 / scene.control_rate_hz();
    ((episode + 1.0) * NS) as u64 * k as u64
}

/// A body's colour in the scene: the object orange, the rest (the hand, and the bottle's
/// table, a fixture) translucent blue.
fn colour(role: BodyRole) -> Value {
    match role {
        BodyRole::Object => json!({"r": 0.9, "g": 0.6, "b": 0.1, "a": 1.0}),
        BodyRole::Hand | BodyRole::Fixture => json!({"r": 0.3, "g": 0.5, "b": 0.9, "a": 0.9}),
    }
}

/// A Foxglove SceneUpdate of one recorded frame: a box per body (a capsule or cylinder is drawn
/// as its bounding box).
fn scene_update(recording: &RolloutRecording, frame: usize, time_ns: u64) -> Value {
    let f = &recording.frames[frame];
    let mut cubes = Vec::new();
    for (body, pose) in recording.bodies.iter().zip(&f.poses) {
        let (size, offset) = match &body.shape {
            BodyShape::Cuboid {
                half_extents_m,
                offset_m,
            } => (half_extents_m.map(|h| 2.0 * h), *offset_m),
            BodyShape::CapsuleZ {
                half_height_m,
                radius_m,
                offset_m,
            }
            | BodyShape::CylinderZ {
                half_height_m,
                radius_m,
                offset_m,
            } => (
                [
                    2.0 * radius_m,
                    2.0 * radius_m,
                    2.0 * (half_height_m + radius_m),
                ],
                *offset_m,
            ),
        };
        let [x, y, z, w] = pose.rotation_xyzw;
        // The shape's offset in the body frame, rotated into the task frame.
        let rotate = |v: [f64; 3]| -> [f64; 3] {
            let (qx, qy, qz) = (x, y, z);
            let t = [
                2.0 * (qy * v[2] - qz * v[1]),
                2.0 * (qz * v[0] - qx * v[2]),
                2.0 * (qx * v[1] - qy * v[0]),
            ];
            [
                v[0] + w * t[0] + (qy * t[2] - qz * t[1]),
                v[1] + w * t[1] + (qz * t[0] - qx * t[2]),
                v[2] + w * t[2] + (qx * t[1] - qy * t[0]),
            ]
        };
        let o = rotate(offset);
        let p = pose.translation_m;
        let r = f32_precision;
        let primitive = json!({
            "pose": {
                "position": {"x": r(p[0] + o[0]), "y": r(p[1] + o[1]), "z": r(p[2] + o[2])},
                "orientation": {"x": r(x), "y": r(y), "z": r(z), "w": r(w)},
            },
            "size": {"x": r(size[0]), "y": r(size[1]), "z": r(size[2])},
            "color": colour(body.role),
        });
        cubes.push(primitive);
    }
    json!({
        "deletions": [],
        "entities": [{
            "timestamp": timestamp(time_ns),
            "frame_id": "task",
            "id": format!("{}", recording.condition),
            "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": false,
            "metadata": [{"key": "seed", "value": recording.seed.to_string()}],
            "arrows": [], "cubes": cubes, "spheres": [], "cylinders": [],
            "lines": [], "triangles": [], "texts": [], "models": [],
        }],
    })
}

/// The mean of each success measure over some rollouts (an empty map for none).
fn mean_measures(rollouts: &[EpisodeReport]) -> Measures {
    let mut means = Measures::new();
    if let Some(first) = rollouts.first() {
        for &measure in first.measures.keys() {
            let total: f64 = rollouts.iter().map(|r| r.measures[&measure]).sum();
            means.insert(measure, total / rollouts.len() as f64);
        }
    }
    means
}

/// Every record of iteration `k`; the rollout topics only with `rollouts` (`[log]
/// rollouts_every`, [`crate::log_settings`]), so that an iteration that does not keep them
/// does not build them.
pub fn iteration_records(
    scene: &Scene,
    state: &TrainState,
    outcome: &IterationOutcome,
    k: usize,
    demo_names: &[String],
    rollouts: bool,
) -> Vec<LogRecord> {
    let start = iteration_start_ns(scene, k);
    let mut records = vec![metrics_record(state, outcome, k, start)];
    for (cond, done) in state.conditions.iter().zip(&outcome.conditions) {
        records.push(correspondence_record(
            &cond.name,
            &done.correspondence,
            scene.horizon(),
            k,
            start,
            demo_names,
        ));
        if rollouts {
            push_rollout_records(&mut records, scene, &cond.name, done, k, start);
        }
    }
    records.push(log_line(
        start,
        summary_text(state, outcome, &(k + 1).to_string(), None),
    ));
    // A stable sort: records of one time keep the order above.
    records.sort_by_key(|r| r.log_time_ns);
    records
}

/// `/metrics` of iteration k at its start: per condition the cost, the KL and its budget,
/// the update's acceptance, η, the step multiplier, the policy KL and the mean measures;
/// the policy loss (null when the policy was not updated) and the wall-clock split.
fn metrics_record(
    state: &TrainState,
    outcome: &IterationOutcome,
    k: usize,
    start: u64,
) -> LogRecord {
    let conditions = state
        .conditions
        .iter()
        .zip(&outcome.conditions)
        .map(|(cond, done)| ConditionMetrics {
            controller_mean_measures: done.controller_mean.measures.clone(),
            eta: done.kl_multiplier,
            kl: done.update_kl,
            kl_budget: done.kl_budget,
            mean_cost: done.mean_cost,
            measures: mean_measures(&done.sample_reports),
            name: cond.name.clone(),
            policy_kl: done.policy_kl,
            policy_measures: mean_measures(&done.policy_reports),
            rejection: done.rejection,
            step_multiplier: cond.step_multiplier,
            update_rejected: done.rejection.is_some(),
        })
        .collect();
    let metrics = IterationMetrics {
        conditions,
        iteration: k,
        policy_loss: outcome.policy_loss,
        wall_seconds: outcome.seconds,
    };
    LogRecord {
        topic: "/metrics".into(),
        schema: Schema::Metrics,
        log_time_ns: start,
        message: message(&metrics),
    }
}

/// `/correspondence/<c>`: the normalised weights ω_it of condition `name`, [T, D] from the
/// flat `weights`, and their mean over the T steps per demonstration.
fn correspondence_record(
    name: &str,
    weights: &[f64],
    horizon: usize,
    k: usize,
    start: u64,
    demo_names: &[String],
) -> LogRecord {
    LogRecord {
        topic: format!("/correspondence/{name}"),
        schema: Schema::Correspondence,
        log_time_ns: start,
        message: message(&Correspondence::new(name, k, demo_names, weights, horizon)),
    }
}

/// A message of the iteration log as the JSON value a record holds.
fn message(m: &impl Serialize) -> Value {
    // Their maps are keyed by strings or measures (serialized as their names), so they
    // always serialize.
    serde_json::to_value(m).expect("an iteration log message serializes to JSON")
}

/// The rollout records of condition `name` at iteration `k`: every sample's every step
/// (`/samples/<c>`) and the 3D scene of its first sample (`/scene/<c>`).
fn push_rollout_records(
    records: &mut Vec<LogRecord>,
    scene: &Scene,
    name: &str,
    done: &gps::ConditionOutcome<EpisodeReport>,
    k: usize,
    start: u64,
) {
    for (n, s) in done.samples.iter().enumerate() {
        push_sample_records(records, scene, name, k, n, s, start);
    }
    let recording = done
        .sample_reports
        .first()
        .and_then(|r| r.recording.as_ref());
    if let Some(recording) = recording {
        for frame in 0..recording.frames.len() {
            let time = start + (recording.frames[frame].time_s * NS) as u64;
            records.push(LogRecord {
                topic: format!("/scene/{name}"),
                schema: Schema::SceneUpdate,
                log_time_ns: time,
                message: scene_update(recording, frame, time),
            });
        }
    }
}

/// `/samples/<c>`: one message per step of sample `n`, stamped with its simulated time,
/// with the marker positions by name, the pressures and the action at f32 precision.
fn push_sample_records(
    records: &mut Vec<LogRecord>,
    scene: &Scene,
    name: &str,
    k: usize,
    n: usize,
    s: &lfd_core::Sample,
    start: u64,
) {
    let dt_ns = (NS / scene.control_rate_hz()) as u64;
    let layout = scene.layout();
    let markers = layout.marker_names();
    let pos = layout.block(BlockKind::MarkerPositions).unwrap_or(0..0);
    let pressures = layout.block(BlockKind::Pressures).unwrap_or(0..0);
    for step in 0..s.horizon() {
        let x = s.state(step);
        let mut marker_map = serde_json::Map::new();
        for (m, marker) in markers.iter().enumerate() {
            let p = &x[pos.start + 3 * m..pos.start + 3 * m + 3];
            marker_map.insert(marker.clone(), json!(f32_precision_all(p)));
        }
        records.push(LogRecord {
            topic: format!("/samples/{name}"),
            schema: Schema::SampleTrajectory,
            log_time_ns: start + step as u64 * dt_ns,
            message: json!({
                "iteration": k,
                "condition": name,
                "sample": n,
                "seed": s.seed,
                "step": step,
                "markers": marker_map,
                "pressures": f32_precision_all(&x[pressures.clone()]),
                "action": f32_precision_all(s.action(step)),
            }),
        });
    }
}

/// "iteration LABEL: cost ... | policy loss ..." with the wall-clock split when `timings`
/// is given (the printed line; the logged one stays deterministic), and the KL warning last.
fn summary_text(
    state: &TrainState,
    outcome: &IterationOutcome,
    label: &str,
    timings: Option<&Timings>,
) -> String {
    let costs: Vec<String> = state
        .conditions
        .iter()
        .zip(&outcome.conditions)
        .map(|(c, done)| format!("{}={:.3e}", c.name, done.mean_cost))
        .collect();
    let policy_loss = match outcome.policy_loss {
        Some(loss) => format!("{loss:.3e}"),
        None => "- (not updated)".into(),
    };
    let mut line = format!(
        "iteration {label}: cost {} | policy loss {policy_loss}",
        costs.join(" ")
    );
    if let Some(t) = timings {
        line += &format!(
            " | {:.1}s sampling, {:.1}s dynamics, {:.1}s trajopt, {:.1}s policy, {:.1}s policy linearisation",
            t.sampling,
            t.dynamics_fit,
            t.trajectory_optimisation,
            t.policy_training,
            t.policy_linearisation
        );
    }
    let names: Vec<&str> = state.conditions.iter().map(|c| c.name.as_str()).collect();
    let done = &outcome.conditions;
    let rejections: Vec<_> = done.iter().map(|c| c.rejection).collect();
    let kl: Vec<f64> = done.iter().map(|c| c.update_kl).collect();
    let budget: Vec<f64> = done.iter().map(|c| c.kl_budget).collect();
    let eta: Vec<f64> = done.iter().map(|c| c.kl_multiplier).collect();
    for warning in rejection_warnings(&names, &rejections, &kl, &budget, &eta) {
        line += &format!(" | {warning}");
    }
    line
}

/// One warning per kind of rejected update (the condition kept its controller), naming the
/// conditions: over budget with their KL, budget and η (the reference logs a warning in
/// that case too), or without a positive-definite Q_uu up to the backward pass's η limit
/// (where the reference stops).
fn rejection_warnings(
    names: &[&str],
    rejected: &[Option<UpdateRejection>],
    kl: &[f64],
    budget: &[f64],
    kl_multiplier: &[f64],
) -> Vec<String> {
    let of_kind = |kind| -> Vec<usize> {
        (0..names.len())
            .filter(|&c| rejected[c] == Some(kind))
            .collect()
    };
    let mut warnings = Vec::new();
    let over = of_kind(UpdateRejection::KlOverBudget);
    if !over.is_empty() {
        let listed: Vec<String> = over
            .iter()
            .map(|&c| {
                format!(
                    "{} KL {:.1} > budget {:.1} at eta {:.1e}",
                    names[c], kl[c], budget[c], kl_multiplier[c]
                )
            })
            .collect();
        warnings.push(format!(
            "warning: KL over budget, previous controller kept: {}",
            listed.join(", ")
        ));
    }
    let indefinite = of_kind(UpdateRejection::QuuNotPositiveDefinite);
    if !indefinite.is_empty() {
        let listed: Vec<&str> = indefinite.iter().map(|&c| names[c]).collect();
        warnings.push(format!(
            "warning: no positive-definite Q_uu up to eta {:.0e}, previous controller kept: {}",
            lfd_core::lqg::ETA_LIMIT,
            listed.join(", ")
        ));
    }
    warnings
}

/// The one-line summary printed after each iteration.
pub fn summary_line(
    state: &TrainState,
    outcome: &IterationOutcome,
    k: usize,
    total: usize,
) -> String {
    let label = format!("{}/{total}", k + 1);
    summary_text(state, outcome, &label, Some(&outcome.seconds))
}

#[cfg(test)]
mod tests {
    use super::{f32_precision, rejection_warnings};

    #[test]
    fn f32_precision_prints_the_shortest_decimal_of_the_f32() {
        let text = |x: f64| serde_json::to_string(&f32_precision(x)).unwrap();
        // An f32 widened to f64 prints as its f32 decimal, not the f64's 17 digits.
        assert_eq!(
            serde_json::to_string(&f64::from(0.1f32)).unwrap(),
            "0.10000000149011612"
        );
        assert_eq!(text(f64::from(0.1f32)), "0.1");
        assert_eq!(text(0.024677652694982975), "0.024677653");
        assert_eq!(text(-0.00036539041025712953), "-0.0003653904");
        assert_eq!(text(0.0), "0.0");
        // It reads back as the same f32, within f32's relative precision of the f64.
        for x in [0.024677652694982975, -3.2e-9, 123456.789, 1.0 / 3.0] {
            let y = f32_precision(x);
            assert_eq!(y as f32, x as f32);
            assert!(((y - x) / x).abs() < 6e-8, "{x} -> {y}");
        }
        // Outside f32's range, kept.
        assert_eq!(f32_precision(1e300), 1e300);
    }

    use gps::{within_trust_region, UpdateRejection};

    #[test]
    fn rejection_warnings_name_only_the_rejected_conditions_by_kind() {
        let names = ["train_centre", "train_left", "train_right", "train_offset"];
        // Within the search's 10% tolerance, far over it, under the budget, and a search
        // that found no positive-definite Q_uu.
        let kl = [32.0, 107.0, 3.0, 0.0];
        let budget = [30.0; 4];
        let eta = [5.0, 1e16, 1e-8, 2.0];
        let mut rejected: Vec<Option<UpdateRejection>> = (0..3)
            .map(|c| {
                (!within_trust_region(kl[c], budget[c])).then_some(UpdateRejection::KlOverBudget)
            })
            .collect();
        rejected.push(Some(UpdateRejection::QuuNotPositiveDefinite));
        assert_eq!(
            rejection_warnings(&names, &rejected, &kl, &budget, &eta),
            [
                "warning: KL over budget, previous controller kept: train_left KL 107.0 > budget 30.0 at eta 1.0e16",
                "warning: no positive-definite Q_uu up to eta 1e16, previous controller kept: train_offset",
            ]
        );
        assert!(rejection_warnings(&names, &[None; 4], &kl, &budget, &eta).is_empty());
    }
}
