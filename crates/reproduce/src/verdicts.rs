//! The paper's claims checked at every training seed: a claim holds when it holds at each
//! seed, and the report names the seeds at which it does.

use serde::Serialize;
use std::collections::BTreeMap;

use gps_eval::claims::check_claims;
use gps_eval::report::EvalReport;

/// One claim at one seed: the verdict and the numbers it was computed from.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeedVerdict {
    pub seed: u64,
    pub holds: bool,
    pub evidence: String,
}

/// One claim over every seed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClaimOverSeeds {
    pub task: hand_sim::Task,
    pub claim: String,
    /// It holds at every seed.
    pub holds: bool,
    /// The seeds at which it holds, in the order the seeds were given.
    pub holds_at_seeds: Vec<u64>,
    /// The numbers of every seed, `seed S: ...` joined by ` | `.
    pub evidence: String,
    pub per_seed: Vec<SeedVerdict>,
}

/// Checks every claim on each seed's reports and joins the verdicts claim by claim.
/// `reports[&seed]` holds that seed's reports (a method whose job failed is absent, and the
/// claims that need it do not hold at that seed).
pub fn claims_over_seeds(
    seeds: &[u64],
    reports: &BTreeMap<u64, Vec<EvalReport>>,
) -> Vec<ClaimOverSeeds> {
    let empty = Vec::new();
    let mut out: Vec<ClaimOverSeeds> = Vec::new();
    for &seed in seeds {
        let checks = check_claims(reports.get(&seed).unwrap_or(&empty));
        for check in checks {
            let verdict = SeedVerdict {
                seed,
                holds: check.holds,
                evidence: check.evidence,
            };
            match out
                .iter_mut()
                .find(|c| c.task == check.task && c.claim == check.claim)
            {
                Some(c) => c.per_seed.push(verdict),
                None => out.push(ClaimOverSeeds {
                    task: check.task,
                    claim: check.claim,
                    holds: false,
                    holds_at_seeds: Vec::new(),
                    evidence: String::new(),
                    per_seed: vec![verdict],
                }),
            }
        }
    }
    for c in &mut out {
        c.holds_at_seeds = c
            .per_seed
            .iter()
            .filter(|v| v.holds)
            .map(|v| v.seed)
            .collect();
        c.holds = c.per_seed.len() == seeds.len() && c.per_seed.iter().all(|v| v.holds);
        c.evidence = c
            .per_seed
            .iter()
            .map(|v| format!("seed {}: {}", v.seed, v.evidence))
            .collect::<Vec<_>>()
            .join(" | ");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use gps_eval::method::Method;
    use gps_eval::report::{mean_std, PlacementReport, SampleReport};

    /// A valve report of `method` whose one sample per test placement rotates `degrees`.
    fn valve(method: Method, degrees: [f64; 4]) -> EvalReport {
        let placements = ["test_a", "test_b", "test_c", "test_d"]
            .iter()
            .zip(degrees)
            .map(|(name, d)| {
                let samples = vec![SampleReport {
                    seed: 7,
                    measures: [(hand_sim::Measure::RotationDeg, d)].into(),
                    trace: None,
                }];
                let (mean, std) = mean_std(&samples);
                PlacementReport {
                    name: name.to_string(),
                    split: lfd_core::Split::Test,
                    samples,
                    mean,
                    std,
                }
            })
            .collect();
        EvalReport {
            task: hand_sim::Task::Valve,
            method,
            run: "r".into(),
            placements,
        }
    }

    #[test]
    fn a_claim_holds_only_where_each_seed_says_so() {
        let reports = BTreeMap::from([
            (1, vec![valve(Method::Ours, [25.0, 30.0, 22.0, 21.0])]),
            (2, vec![valve(Method::Ours, [25.0, 30.0, 22.0, 12.0])]),
            (3, vec![valve(Method::Ours, [40.0, 30.0, 22.0, 21.0])]),
        ]);
        let claims = claims_over_seeds(&[1, 2, 3], &reports);
        let ours = claims
            .iter()
            .find(|c| c.claim.starts_with("ours rotates"))
            .expect("the valve claim for ours");
        assert_eq!(ours.holds_at_seeds, [1, 3]);
        assert!(!ours.holds);
        assert_eq!(ours.per_seed.len(), 3);
        assert!(
            ours.evidence.contains("seed 2: ours: test_a 25.0°"),
            "{}",
            ours.evidence
        );
        // The baselines were not evaluated at any seed: their claims hold nowhere.
        let single = claims
            .iter()
            .find(|c| c.claim.starts_with("single_demo_1"))
            .unwrap();
        assert!(single.holds_at_seeds.is_empty() && !single.holds);

        let all_good = BTreeMap::from([
            (1, vec![valve(Method::Ours, [25.0; 4])]),
            (2, vec![valve(Method::Ours, [26.0; 4])]),
        ]);
        let ours = claims_over_seeds(&[1, 2], &all_good).remove(0);
        assert!(ours.holds && ours.holds_at_seeds == [1, 2]);
        // A seed with no reports at all does not count as holding.
        let ours = claims_over_seeds(&[1, 2, 3], &all_good).remove(0);
        assert!(!ours.holds && ours.holds_at_seeds == [1, 2]);
    }
}
