//! Checks of the dynamics-fitting kinds: `gauss_fit_joint_prior` (rtol 1e-8) and
//! `dynamics_fit_gmm_prior` (rtol 1e-6 for Fm/fv/dyn_covar, prior_eval, gmm and
//! prior_initial_state; exact for the GMM's K and N).

use crate::common::{compare, compare_scalar, Array, Case, Check};
use lfd_core::dynamics_fit::{fit_dynamics_with_prior, DynamicsPriorGmm, GmmPriorConfig};
use lfd_core::gmm::{EmStop, Gmm, GmmInit};
use lfd_core::joint_gaussian_fit::{gauss_fit_joint_prior, NiwPrior, Regulariser};
use lfd_core::trajectory_batch::TrajectoryBatch;
use serde_json::Value;

const RTOL_GAUSS_FIT: f64 = 1e-8;
const RTOL_DYNAMICS: f64 = 1e-6;

/// The case kinds this module checks, with their check functions.
pub fn checks() -> Vec<(&'static str, Check)> {
    vec![
        ("gauss_fit_joint_prior", check_gauss_fit as Check),
        ("dynamics_fit_gmm_prior", check_dynamics_fit as Check),
    ]
}

fn err<E: std::fmt::Display>(what: &str) -> impl FnOnce(E) -> String + '_ {
    move |e| format!("{what}: {e}")
}

fn array(v: &Value, key: &str) -> Result<Array, String> {
    Array::from_value(&v[key]).map_err(|e| format!("{key}: {e}"))
}

fn number(v: &Value, key: &str) -> Result<f64, String> {
    v[key]
        .as_f64()
        .ok_or_else(|| format!("{key}: not a number"))
}

fn usize_of(v: &Value, key: &str) -> Result<usize, String> {
    v[key]
        .as_u64()
        .map(|x| x as usize)
        .ok_or_else(|| format!("{key}: not a non-negative integer"))
}

/// The NIW prior stored under `v` (mu0, Phi, m, n0).
fn niw(v: &Value) -> Result<NiwPrior, String> {
    Ok(NiwPrior {
        mu0: array(v, "mu0")?.data,
        phi: array(v, "Phi")?.data,
        m: number(v, "m")?,
        n0: number(v, "n0")?,
    })
}

fn compare_niw(key: &str, ours: &NiwPrior, reference: &NiwPrior, rtol: f64) -> Result<(), String> {
    compare(&format!("{key}.mu0"), &ours.mu0, &reference.mu0, rtol)?;
    compare(&format!("{key}.Phi"), &ours.phi, &reference.phi, rtol)?;
    compare_scalar(&format!("{key}.m"), ours.m, reference.m, rtol)?;
    compare_scalar(&format!("{key}.n0"), ours.n0, reference.n0, rtol)
}

fn check_gauss_fit(case: &Case) -> Result<(), String> {
    let pts = case.input("pts")?;
    let sig_reg = case.input("sig_reg")?;
    let prior = niw(&case.inputs)?;
    let cond_dim = usize_of(&case.inputs, "dX")?;
    let out_dim = usize_of(&case.inputs, "dU")?;
    if cond_dim + out_dim != prior.dim() {
        return Err(format!(
            "inputs.dX + inputs.dU = {} but mu0 has {}",
            cond_dim + out_dim,
            prior.dim()
        ));
    }
    let fit = gauss_fit_joint_prior(
        &pts.data,
        &case.input("dwts")?.data,
        &prior,
        cond_dim,
        Regulariser::Matrix(&sig_reg.data),
    )
    .map_err(err("gauss_fit_joint_prior"))?;
    compare("fd", &fit.gain, &case.output("fd")?.data, RTOL_GAUSS_FIT)?;
    compare("fc", &fit.bias, &case.output("fc")?.data, RTOL_GAUSS_FIT)?;
    compare(
        "dynsig",
        &fit.covariance,
        &case.output("dynsig")?.data,
        RTOL_GAUSS_FIT,
    )
}

/// The prior configuration recorded in the case, checked against the defaults.
fn prior_config(case: &Case) -> Result<GmmPriorConfig, String> {
    let hp = &case.config["prior_hyperparams"];
    let config = GmmPriorConfig {
        min_samples_per_cluster: usize_of(hp, "min_samples_per_cluster")?,
        max_clusters: usize_of(hp, "max_clusters")?,
        max_samples: usize_of(hp, "max_samples")?,
        strength: number(hp, "strength")?,
        max_iterations: usize_of(&case.config, "gmm_em_max_iterations")?,
    };
    if config != GmmPriorConfig::default() {
        return Err(format!(
            "config.prior_hyperparams {config:?} differ from GmmPriorConfig::default()"
        ));
    }
    Ok(config)
}

/// The batch X [N][T][dX], U [N][T][dU] of the case.
pub fn batch_of(case: &Case) -> Result<TrajectoryBatch, String> {
    let x = case.input("X")?;
    let u = case.input("U")?;
    if x.shape.len() != 3 || u.shape.len() != 3 {
        return Err(format!(
            "inputs.X / inputs.U: shapes {:?}, {:?}",
            x.shape, u.shape
        ));
    }
    TrajectoryBatch::new(
        x.shape[0], x.shape[1], x.shape[2], u.shape[2], x.data, u.data,
    )
    .map_err(err("inputs.X/U"))
}

/// The prior after the reference's single `update`, replaying EM from `gmm_init_cidx`.
pub fn fitted_prior(case: &Case, batch: &TrajectoryBatch) -> Result<DynamicsPriorGmm, String> {
    let cidx: Vec<usize> = case
        .input("gmm_init_cidx")?
        .data
        .iter()
        .map(|&c| c as usize)
        .collect();
    let mut prior = DynamicsPriorGmm::new(prior_config(case)?).map_err(err("prior"))?;
    prior
        .update(batch, GmmInit::Assignment(&cidx))
        .map_err(err("prior update"))?;
    Ok(prior)
}

fn check_dynamics_fit(case: &Case) -> Result<(), String> {
    let batch = batch_of(case)?;
    let regularization = case.input_f64("regularization")?;
    let prior = fitted_prior(case, &batch)?;
    let gmm = prior.gmm().ok_or("prior has no mixture after update")?;

    // The mixture after EM replayed from gmm_init_cidx.
    let ref_gmm = &case.outputs["gmm"];
    let (k_ref, n_ref) = (usize_of(ref_gmm, "K")?, usize_of(ref_gmm, "N")?);
    if gmm.clusters() != k_ref || gmm.point_count() != n_ref {
        return Err(format!(
            "gmm.K/N: ours {}/{}, reference {k_ref}/{n_ref}",
            gmm.clusters(),
            gmm.point_count()
        ));
    }
    compare(
        "gmm.mu",
        gmm.means(),
        &array(ref_gmm, "mu")?.data,
        RTOL_DYNAMICS,
    )?;
    compare(
        "gmm.sigma",
        gmm.covariances(),
        &array(ref_gmm, "sigma")?.data,
        RTOL_DYNAMICS,
    )?;
    compare(
        "gmm.logmass",
        gmm.log_mass(),
        &array(ref_gmm, "logmass")?.data,
        RTOL_DYNAMICS,
    )?;
    compare(
        "gmm.mass",
        gmm.mass(),
        &array(ref_gmm, "mass")?.data,
        RTOL_DYNAMICS,
    )?;
    let stop = case.config["gmm_em_stop"][0].as_str().unwrap_or("");
    if let Some(itr) = stop.strip_prefix("GMM converged on itr=") {
        let updates: usize = itr
            .split('/')
            .next()
            .and_then(|s| s.parse().ok())
            .unwrap_or(0);
        if gmm.em_stop() != EmStop::Converged || gmm.em_updates() != updates {
            return Err(format!(
                "EM stop: ours {:?} after {} updates, reference `{stop}`",
                gmm.em_stop(),
                gmm.em_updates()
            ));
        }
    }

    // The fit itself.
    let dynamics =
        fit_dynamics_with_prior(&batch, &prior, regularization).map_err(err("dynamics fit"))?;
    compare(
        "Fm",
        &dynamics.matrix,
        &case.output("Fm")?.data,
        RTOL_DYNAMICS,
    )?;
    compare(
        "fv",
        &dynamics.offset,
        &case.output("fv")?.data,
        RTOL_DYNAMICS,
    )?;
    compare(
        "dyn_covar",
        &dynamics.covariance,
        &case.output("dyn_covar")?.data,
        RTOL_DYNAMICS,
    )?;

    // prior_eval: the NIW step alone from the reference prior, and eval of the rebuilt GMM.
    let (dx, du) = (batch.state_dim(), batch.action_dim());
    let rebuilt = Gmm::from_parameters(
        2 * dx + du,
        n_ref,
        array(ref_gmm, "mu")?.data,
        array(ref_gmm, "sigma")?.data,
        array(ref_gmm, "logmass")?.data,
    )
    .map_err(err("rebuilt gmm"))?;
    let strength = prior.config().strength;
    let entries = case.outputs["prior_eval"]
        .as_array()
        .ok_or("outputs.prior_eval: not a list")?;
    if entries.is_empty() {
        return Err("outputs.prior_eval: empty".into());
    }
    for entry in entries {
        let t = usize_of(entry, "t")?;
        let key = format!("prior_eval[t={t}]");
        let pts = array(entry, "pts")?.data;
        let reference = niw(entry)?;
        let step = gauss_fit_joint_prior(
            &pts,
            &vec![1.0 / batch.count() as f64; batch.count()],
            &reference,
            dx + du,
            Regulariser::ConditioningBlockAllEntries(regularization),
        )
        .map_err(err(&key))?;
        let fm = &case.output("Fm")?.data[t * dx * (dx + du)..(t + 1) * dx * (dx + du)];
        let fv = &case.output("fv")?.data[t * dx..(t + 1) * dx];
        let cov = &case.output("dyn_covar")?.data[t * dx * dx..(t + 1) * dx * dx];
        compare(&format!("{key} NIW step Fm"), &step.gain, fm, RTOL_DYNAMICS)?;
        compare(&format!("{key} NIW step fv"), &step.bias, fv, RTOL_DYNAMICS)?;
        compare(
            &format!("{key} NIW step dyn_covar"),
            &step.covariance,
            cov,
            RTOL_DYNAMICS,
        )?;
        let from_rebuilt = rebuilt.niw_prior(&pts, strength).map_err(err(&key))?;
        compare_niw(
            &format!("{key} rebuilt-GMM eval"),
            &from_rebuilt,
            &reference,
            RTOL_DYNAMICS,
        )?;
        let from_ours = prior.eval(&pts).map_err(err(&key))?;
        compare_niw(
            &format!("{key} eval"),
            &from_ours,
            &reference,
            RTOL_DYNAMICS,
        )?;
    }

    let initial = prior.initial_state().map_err(err("initial_state"))?;
    compare_niw(
        "prior_initial_state",
        &initial,
        &niw(&case.outputs["prior_initial_state"])?,
        RTOL_DYNAMICS,
    )
}
