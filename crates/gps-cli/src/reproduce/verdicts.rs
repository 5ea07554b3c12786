//! The paper's claims checked at every training seed: a claim holds when it holds at each
//! seed, and the report names the seeds at which it does.

use serde::Serialize;
use std::collections::BTreeMap;

use crate::claims::check_claims;
use crate::eval::EvalReport;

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
    pub task: String,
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
