//! The paper's claims (docs/design.md 10), checked against evaluation reports: each check
//! is computed from the per-placement means (or success counts) and reports the numbers it
//! used, whether it holds or not.

use serde::Serialize;

use hand_sim::{Measure, Task};
use lfd_core::Split;

use crate::method::Method;
use crate::report::{EvalReport, PlacementReport};

/// Valve: ours rotates at least this far from centre on average at every test placement (deg).
pub const VALVE_OURS_MIN_DEG: f64 = 20.0;
/// Valve: a baseline fails at a placement where its mean rotation is below this (deg).
pub const VALVE_BASELINE_FAIL_DEG: f64 = 10.0;
/// Valve: the oracle's average rotation is within this fraction of ours.
pub const VALVE_ORACLE_TOLERANCE: f64 = 0.25;
/// Abacus: the yellow bead moves at least this far on average (cm) ...
pub const ABACUS_YELLOW_MIN_CM: f64 = 6.0;
/// ... while each other bead moves less than this (cm).
pub const ABACUS_OTHER_MAX_CM: f64 = 1.5;
/// Bottle: the fraction of samples that must grasp and hold the bottle (9 of 10).
pub const BOTTLE_MIN_SUCCESS_FRACTION: f64 = 0.9;

/// The outcome of one claim.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClaimCheck {
    pub task: Task,
    /// The claim in words, with its thresholds.
    pub claim: String,
    pub holds: bool,
    /// The numbers the verdict was computed from.
    pub evidence: String,
}

fn find(reports: &[EvalReport], task: Task, method: Method) -> Option<&EvalReport> {
    reports
        .iter()
        .find(|r| r.task == task && r.method == method)
}

fn mean_of(p: &PlacementReport, measure: Measure) -> f64 {
    p.mean.get(&measure).copied().unwrap_or(f64::NAN)
}

fn missing(task: Task, claim: String, method: Method) -> ClaimCheck {
    ClaimCheck {
        task,
        claim,
        holds: false,
        evidence: format!("method `{method}` was not evaluated"),
    }
}

/// "name mean" for every placement, e.g. `test_a 23.1, test_b 4.2`.
fn listing(report: &EvalReport, key: Measure, unit: &str) -> String {
    report
        .placements
        .iter()
        .map(|p| format!("{} {:.1}{unit}", p.name, mean_of(p, key)))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Valve: ours ≥ 20° at every placement; each single-demo baseline and the hand-designed one
/// below 10° at one or more; the oracle's average within 25 % of ours.
fn valve_claims(reports: &[EvalReport]) -> Vec<ClaimCheck> {
    let key = Measure::RotationDeg;
    let valve = Task::Valve;
    let mut out = Vec::new();
    let claim = format!(
        "ours rotates the valve at least {VALVE_OURS_MIN_DEG}° on average at every test placement"
    );
    out.push(match find(reports, valve, Method::Ours) {
        None => missing(valve, claim, Method::Ours),
        Some(r) => ClaimCheck {
            task: valve,
            holds: !r.placements.is_empty()
                && r.placements
                    .iter()
                    .all(|p| mean_of(p, key) >= VALVE_OURS_MIN_DEG),
            evidence: format!("ours: {}", listing(r, key, "°")),
            claim,
        },
    });
    for method in [
        Method::SingleDemo(1),
        Method::SingleDemo(2),
        Method::HandDesigned,
    ] {
        let claim = format!("{method} falls below {VALVE_BASELINE_FAIL_DEG}° on average at one or more test placements");
        out.push(match find(reports, valve, method) {
            None => missing(valve, claim, method),
            Some(r) => ClaimCheck {
                task: valve,
                holds: r
                    .placements
                    .iter()
                    .any(|p| mean_of(p, key) < VALVE_BASELINE_FAIL_DEG),
                evidence: format!("{method}: {}", listing(r, key, "°")),
                claim,
            },
        });
    }
    let claim = format!(
        "the oracle's average rotation over the test placements is within {:.0}% of ours",
        100.0 * VALVE_ORACLE_TOLERANCE
    );
    out.push(match (find(reports, valve, Method::Ours), find(reports, valve, Method::Oracle)) {
        (None, _) => missing(valve, claim, Method::Ours),
        (_, None) => missing(valve, claim, Method::Oracle),
        (Some(ours), Some(oracle)) => {
            let average = |r: &EvalReport| r.placements.iter().map(|p| mean_of(p, key)).sum::<f64>() / r.placements.len().max(1) as f64;
            let (a_ours, a_oracle) = (average(ours), average(oracle));
            let relative = (a_oracle - a_ours).abs() / a_ours;
            ClaimCheck {
                task: valve,
                holds: relative <= VALVE_ORACLE_TOLERANCE,
                evidence: format!(
                    "average over placements: ours {a_ours:.1}°, oracle {a_oracle:.1}° (difference {:.0}% of ours)",
                    100.0 * relative
                ),
                claim,
            }
        }
    });
    out
}

/// Whether a placement's averages push the yellow bead ≥ 6 cm and each other bead < 1.5 cm.
pub fn abacus_yellow_only(p: &PlacementReport) -> bool {
    mean_of(p, Measure::YellowCm) >= ABACUS_YELLOW_MIN_CM
        && mean_of(p, Measure::OrangeCm) < ABACUS_OTHER_MAX_CM
        && mean_of(p, Measure::RedCm) < ABACUS_OTHER_MAX_CM
}

fn abacus_listing(r: &EvalReport) -> String {
    r.placements
        .iter()
        .map(|p| {
            format!(
                "{} yellow {:.1}/orange {:.1}/red {:.1} cm ({})",
                p.name,
                mean_of(p, Measure::YellowCm),
                mean_of(p, Measure::OrangeCm),
                mean_of(p, Measure::RedCm),
                if abacus_yellow_only(p) { "ok" } else { "fails" }
            )
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// Abacus: ours pushes only the yellow bead at every placement; every baseline but the
/// oracle fails that at one or more placements.
fn abacus_claims(reports: &[EvalReport]) -> Vec<ClaimCheck> {
    let task_rule = format!(
        "moves the yellow bead at least {ABACUS_YELLOW_MIN_CM} cm on average while each other bead moves less than {ABACUS_OTHER_MAX_CM} cm"
    );
    let abacus = Task::Abacus;
    let mut out = Vec::new();
    let claim = format!("at every placement ours {task_rule}");
    out.push(match find(reports, abacus, Method::Ours) {
        None => missing(abacus, claim, Method::Ours),
        Some(r) => ClaimCheck {
            task: abacus,
            holds: !r.placements.is_empty() && r.placements.iter().all(abacus_yellow_only),
            evidence: format!("ours: {}", abacus_listing(r)),
            claim,
        },
    });
    for method in [
        Method::SingleDemo(1),
        Method::SingleDemo(2),
        Method::HandDesignedN(1),
        Method::HandDesignedN(2),
    ] {
        let claim = format!(
            "{method} fails at one or more placements to do what ours does (it {task_rule})"
        );
        out.push(match find(reports, abacus, method) {
            None => missing(abacus, claim, method),
            Some(r) => ClaimCheck {
                task: abacus,
                holds: r.placements.iter().any(|p| !abacus_yellow_only(p)),
                evidence: format!("{method}: {}", abacus_listing(r)),
                claim,
            },
        });
    }
    out
}

/// The number of samples of a placement that grasped and held the bottle.
pub fn bottle_successes(p: &PlacementReport) -> usize {
    p.samples
        .iter()
        .filter(|s| s.measures.get(&Measure::Success).copied() == Some(1.0))
        .count()
}

/// The fewest successes out of `n` samples that satisfy the claim: ⌈0.9 n⌉ (9 of 10).
pub fn bottle_required_successes(n: usize) -> usize {
    (BOTTLE_MIN_SUCCESS_FRACTION * n as f64 - 1e-9).ceil() as usize
}

/// Bottle: ours and the hand-designed baseline grasp and hold the bottle in at least 9 of 10
/// samples at every test placement (a report may hold training placements too; they are
/// shown in the report's tables, not used here).
fn bottle_claims(reports: &[EvalReport]) -> Vec<ClaimCheck> {
    let bottle = Task::Bottle;
    [Method::Ours, Method::HandDesigned]
        .iter()
        .map(|&method| {
            let claim = format!(
                "{method} grasps and holds the bottle in at least {:.0}% of the samples (9 of 10) at every test placement",
                100.0 * BOTTLE_MIN_SUCCESS_FRACTION
            );
            match find(reports, bottle, method) {
                None => missing(bottle, claim, method),
                Some(r) => {
                    let test: Vec<&PlacementReport> =
                        r.placements.iter().filter(|p| p.split == Split::Test).collect();
                    ClaimCheck {
                    task: bottle,
                    holds: !test.is_empty()
                        && test.iter().all(|p| bottle_successes(p) >= bottle_required_successes(p.samples.len())),
                    evidence: format!(
                        "{method}: {}",
                        test
                            .iter()
                            .map(|p| format!("{} {}/{}", p.name, bottle_successes(p), p.samples.len()))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                    claim,
                }
                }
            }
        })
        .collect()
}

/// Every claim of the tasks that have at least one report in `reports`, in task order.
pub fn check_claims(reports: &[EvalReport]) -> Vec<ClaimCheck> {
    let has = |task: Task| reports.iter().any(|r| r.task == task);
    let mut out = Vec::new();
    if has(Task::Valve) {
        out.extend(valve_claims(reports));
    }
    if has(Task::Abacus) {
        out.extend(abacus_claims(reports));
    }
    if has(Task::Bottle) {
        out.extend(bottle_claims(reports));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::{mean_std, SampleReport};
    use lfd_core::Split;
    use std::collections::BTreeMap;

    fn placement(name: &str, rows: &[&[(Measure, f64)]]) -> PlacementReport {
        let samples: Vec<SampleReport> = rows
            .iter()
            .enumerate()
            .map(|(i, r)| SampleReport {
                seed: i as u64,
                measures: r.iter().copied().collect::<BTreeMap<_, _>>(),
                trace: None,
            })
            .collect();
        let (mean, std) = mean_std(&samples);
        PlacementReport {
            name: name.into(),
            split: Split::Test,
            samples,
            mean,
            std,
        }
    }

    fn valve(method: Method, means: [f64; 4]) -> EvalReport {
        EvalReport {
            task: Task::Valve,
            method,
            run: String::new(),
            // two samples per placement, ±1° about the mean
            placements: ["test_a", "test_b", "test_c", "test_d"]
                .iter()
                .zip(means)
                .map(|(n, m)| {
                    placement(
                        n,
                        &[
                            &[(Measure::RotationDeg, m - 1.0)],
                            &[(Measure::RotationDeg, m + 1.0)],
                        ],
                    )
                })
                .collect(),
        }
    }

    #[test]
    fn valve_claims_follow_the_means() {
        let reports = vec![
            valve(Method::Ours, [30.0, 25.0, 21.0, 40.0]),
            valve(Method::SingleDemo(1), [30.0, 5.0, 30.0, 30.0]),
            valve(Method::SingleDemo(2), [30.0, 30.0, 30.0, 30.0]),
            valve(Method::Oracle, [25.0, 25.0, 25.0, 25.0]),
            valve(Method::HandDesigned, [9.9, 30.0, 30.0, 30.0]),
        ];
        let c = check_claims(&reports);
        assert_eq!(c.len(), 5);
        assert!(c[0].holds, "{c:?}");
        assert!(c[0].evidence.contains("test_c 21.0°"));
        assert!(c[1].holds && !c[2].holds && c[3].holds);
        // ours averages 29, the oracle 25: 13.8 % apart.
        assert!(c[4].holds, "{}", c[4].evidence);
        let mut worse = reports.clone();
        worse[0] = valve(Method::Ours, [30.0, 19.0, 30.0, 30.0]);
        worse[3] = valve(Method::Oracle, [10.0, 10.0, 10.0, 10.0]);
        let c = check_claims(&worse);
        assert!(!c[0].holds && !c[4].holds);
        worse.retain(|r| r.method != Method::Oracle);
        let c = check_claims(&worse);
        assert!(!c[4].holds && c[4].evidence.contains("not evaluated"));
    }

    fn abacus(method: Method, beads: &[(f64, f64, f64)]) -> EvalReport {
        EvalReport {
            task: Task::Abacus,
            method,
            run: String::new(),
            placements: beads
                .iter()
                .enumerate()
                .map(|(i, &(y, o, r))| {
                    placement(
                        &format!("p{i}"),
                        &[&[
                            (Measure::YellowCm, y),
                            (Measure::OrangeCm, o),
                            (Measure::RedCm, r),
                        ]],
                    )
                })
                .collect(),
        }
    }

    #[test]
    fn abacus_claims_need_yellow_far_and_others_still() {
        let good = [(8.0, 0.1, 0.0), (6.0, 1.4, 1.4)];
        let reports = vec![
            abacus(Method::Ours, &good),
            abacus(Method::SingleDemo(1), &[(8.0, 0.0, 0.0), (5.9, 0.0, 0.0)]),
            abacus(Method::SingleDemo(2), &good),
            abacus(
                Method::HandDesignedN(1),
                &[(8.0, 0.0, 1.5), (8.0, 0.0, 0.0)],
            ),
            abacus(
                Method::HandDesignedN(2),
                &[(8.0, 2.0, 0.0), (8.0, 0.0, 0.0)],
            ),
        ];
        let c = check_claims(&reports);
        assert_eq!(c.len(), 5);
        assert!(c[0].holds, "{c:?}");
        assert!(c[1].holds && !c[2].holds && c[3].holds && c[4].holds);
        assert!(
            c[2].evidence
                .contains("p1 yellow 6.0/orange 1.4/red 1.4 cm (ok)"),
            "{}",
            c[2].evidence
        );
    }

    #[test]
    fn bottle_claims_count_successes() {
        assert_eq!(bottle_required_successes(10), 9);
        assert_eq!(bottle_required_successes(2), 2);
        assert_eq!(bottle_required_successes(3), 3);
        assert_eq!(bottle_required_successes(20), 18);
        let rows = |successes: usize| -> EvalReport {
            let s: Vec<[(Measure, f64); 2]> = (0..10)
                .map(|i| {
                    [
                        (Measure::Success, if i < successes { 1.0 } else { 0.0 }),
                        (Measure::HeightM, 0.1),
                    ]
                })
                .collect();
            let refs: Vec<&[(Measure, f64)]> = s.iter().map(|r| &r[..]).collect();
            EvalReport {
                task: Task::Bottle,
                method: Method::Ours,
                run: String::new(),
                placements: vec![placement("test_a", &refs)],
            }
        };
        let ours = rows(9);
        let mut hand = rows(8);
        hand.method = Method::HandDesigned;
        let c = check_claims(&[ours, hand]);
        assert!(c[0].holds && c[0].evidence.contains("test_a 9/10"));
        assert!(!c[1].holds && c[1].evidence.contains("test_a 8/10"));
    }
}
