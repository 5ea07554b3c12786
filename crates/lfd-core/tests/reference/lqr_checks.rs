//! Reference checks of the KL-constrained LQG and the BADMM cost augmentation.

use crate::common::{compare, compare_scalar, Case, Check, RTOL_DGD, RTOL_EXACT_PASS};
use lfd_core::badmm::BadmmDuals;
use lfd_core::lqg::{
    backward_pass_traced, dual_gradient_descent, forward_pass, trajectory_kl, BackwardResult,
    BackwardTrace, BadmmAugmentation, CostAugmentation, DualSettings, TrajOptAugmentation,
};
use lfd_core::{LinearDynamics, LinearGaussianController, QuadraticCost};

/// The case kinds this module checks, with their check functions.
pub fn checks() -> Vec<(&'static str, Check)> {
    vec![
        ("lqr_forward", check_forward as Check),
        ("lqr_backward_trajopt", check_backward_trajopt),
        ("lqr_backward_badmm", check_backward_badmm),
        ("lqr_dgd", check_dgd),
        ("traj_distr_kl", check_traj_distr_kl),
        ("badmm_compute_costs", check_badmm_costs),
    ]
}

pub fn sizes(case: &Case) -> Result<(usize, usize, usize), String> {
    let get = |k: &str| {
        case.config[k]
            .as_u64()
            .map(|v| v as usize)
            .ok_or_else(|| format!("config.{k}: not an integer"))
    };
    Ok((get("T")?, get("dX")?, get("dU")?))
}

fn err<E: std::fmt::Display>(what: &str) -> impl Fn(E) -> String + '_ {
    move |e| format!("{what}: {e}")
}

/// A controller from inputs `{prefix}K`, `{prefix}k`, `{prefix}pol_covar`.
pub fn controller(
    case: &Case,
    prefix: &str,
    t: usize,
    dx: usize,
    du: usize,
) -> Result<LinearGaussianController, String> {
    let gain = case.input(&format!("{prefix}K"))?.data;
    let bias = case.input(&format!("{prefix}k"))?.data;
    let cov = case.input(&format!("{prefix}pol_covar"))?.data;
    LinearGaussianController::new(t, dx, du, gain, bias, cov).map_err(err(prefix))
}

pub fn dynamics_from(
    v: &serde_json::Value,
    t: usize,
    dx: usize,
    du: usize,
    with_cov: bool,
) -> Result<LinearDynamics, String> {
    let arr = |k: &str| {
        crate::common::Array::from_value(&v[k])
            .map(|a| a.data)
            .map_err(|e| format!("{k}: {e}"))
    };
    let cov = if with_cov {
        arr("dyn_covar")?
    } else {
        vec![0.0; t * dx * dx]
    };
    LinearDynamics::new(t, dx, du, arr("Fm")?, arr("fv")?, cov).map_err(err("dynamics"))
}

pub fn cost(case: &Case, t: usize, dx: usize, du: usize) -> Result<QuadraticCost, String> {
    QuadraticCost::new(
        t,
        dx,
        du,
        case.input("Cm")?.data,
        case.input("cv")?.data,
        vec![0.0; t],
    )
    .map_err(err("cost"))
}

pub fn max_ent(case: &Case) -> f64 {
    case.inputs["max_ent_traj"]
        .as_f64()
        .or_else(|| case.config["max_ent_traj"].as_f64())
        .unwrap_or(0.0)
}

fn check_forward(case: &Case) -> Result<(), String> {
    let (t, dx, du) = sizes(case)?;
    let c = controller(case, "", t, dx, du)?;
    let dynamics = dynamics_from(&case.inputs, t, dx, du, true)?;
    let m = forward_pass(
        &c,
        &dynamics,
        &case.input("x0mu")?.data,
        &case.input("x0sigma")?.data,
    )
    .map_err(err("forward_pass"))?;
    compare("mu", &m.mean, &case.output("mu")?.data, RTOL_EXACT_PASS)?;
    compare(
        "sigma",
        &m.covariance,
        &case.output("sigma")?.data,
        RTOL_EXACT_PASS,
    )
}

/// Compares a backward pass result and trace with the case's outputs.
fn compare_backward(
    case: &Case,
    result: &BackwardResult,
    trace: &BackwardTrace,
) -> Result<(), String> {
    compare_controller(case, &result.controller, RTOL_EXACT_PASS)?;
    compare_scalar(
        "eta",
        result.kl_multiplier,
        case.output_f64("eta")?,
        RTOL_EXACT_PASS,
    )?;
    let attempts = case.output("eta_attempts")?.data;
    if attempts.len() != result.etas_tried.len() {
        return Err(format!(
            "eta_attempts: {} sweeps, reference {}",
            result.etas_tried.len(),
            attempts.len()
        ));
    }
    compare(
        "eta_attempts",
        &result.etas_tried,
        &attempts,
        RTOL_EXACT_PASS,
    )?;
    if case.outputs.get("debug").is_some() {
        let dbg = |k: &str| {
            crate::common::Array::from_value(&case.outputs["debug"][k])
                .map(|a| a.data)
                .map_err(|e| format!("outputs.debug.{k}: {e}"))
        };
        compare(
            "debug.fCm",
            &trace.cost_hessian,
            &dbg("fCm")?,
            RTOL_EXACT_PASS,
        )?;
        compare(
            "debug.fcv",
            &trace.cost_gradient,
            &dbg("fcv")?,
            RTOL_EXACT_PASS,
        )?;
        compare("debug.Qtt", &trace.q_hessian, &dbg("Qtt")?, RTOL_EXACT_PASS)?;
        compare("debug.Qt", &trace.q_gradient, &dbg("Qt")?, RTOL_EXACT_PASS)?;
        compare(
            "debug.Vxx",
            &trace.value_hessian,
            &dbg("Vxx")?,
            RTOL_EXACT_PASS,
        )?;
        compare(
            "debug.Vx",
            &trace.value_gradient,
            &dbg("Vx")?,
            RTOL_EXACT_PASS,
        )?;
    }
    Ok(())
}

pub fn compare_controller(
    case: &Case,
    c: &LinearGaussianController,
    rtol: f64,
) -> Result<(), String> {
    let (t, du) = (c.horizon(), c.action_dim());
    let per_step = |f: fn(&LinearGaussianController, usize) -> &[f64]| -> Vec<f64> {
        (0..t).flat_map(|s| f(c, s).to_vec()).collect()
    };
    compare("K", c.gains(), &case.output("K")?.data, rtol)?;
    compare("k", c.biases(), &case.output("k")?.data, rtol)?;
    compare(
        "pol_covar",
        c.covariances(),
        &case.output("pol_covar")?.data,
        rtol,
    )?;
    let chol = per_step(LinearGaussianController::chol_covariance);
    compare(
        "chol_pol_covar",
        &chol,
        &case.output("chol_pol_covar")?.data,
        rtol,
    )?;
    let prec = per_step(LinearGaussianController::precision);
    debug_assert_eq!(prec.len(), t * du * du);
    compare(
        "inv_pol_covar",
        &prec,
        &case.output("inv_pol_covar")?.data,
        rtol,
    )
}

fn check_backward_trajopt(case: &Case) -> Result<(), String> {
    let (t, dx, du) = sizes(case)?;
    let prev = controller(case, "prev_", t, dx, du)?;
    let cost = cost(case, t, dx, du)?;
    let aug = TrajOptAugmentation::new(&cost, &prev, max_ent(case))
        .map_err(err("TrajOptAugmentation"))?;
    let dynamics = dynamics_from(&case.inputs, t, dx, du, false)?;
    let (result, trace) = backward_pass_traced(&dynamics, &aug, case.input_f64("eta")?, 0)
        .map_err(err("backward_pass"))?;
    compare_backward(case, &result, &trace)
}

/// The policy linearisation (pol_K, pol_k, pol_S) and the duals of a BADMM case.
fn badmm_inputs(
    case: &Case,
    t: usize,
    dx: usize,
    du: usize,
) -> Result<(LinearGaussianController, BadmmDuals), String> {
    let policy = LinearGaussianController::new(
        t,
        dx,
        du,
        case.input("pol_K")?.data,
        case.input("pol_k")?.data,
        case.input("pol_S")?.data,
    )
    .map_err(err("policy linearisation"))?;
    let duals = BadmmDuals::from_parts(
        t,
        dx,
        du,
        case.input("lambda_K")?.data,
        case.input("lambda_k")?.data,
        case.input("pol_wt")?.data,
    )
    .map_err(err("BADMM duals"))?;
    Ok((policy, duals))
}

fn check_backward_badmm(case: &Case) -> Result<(), String> {
    let (t, dx, du) = sizes(case)?;
    let current = controller(case, "prev_", t, dx, du)?;
    let (policy, duals) = badmm_inputs(case, t, dx, du)?;
    let aug = BadmmAugmentation::new(
        &cost(case, t, dx, du)?,
        &current,
        &policy,
        &duals,
        max_ent(case),
    )
    .map_err(err("BadmmAugmentation"))?;
    let dynamics = dynamics_from(&case.inputs, t, dx, du, false)?;
    let (result, trace) = backward_pass_traced(&dynamics, &aug, case.input_f64("eta")?, 0)
        .map_err(err("backward_pass"))?;
    compare_backward(case, &result, &trace)
}

fn check_badmm_costs(case: &Case) -> Result<(), String> {
    let (t, dx, du) = sizes(case)?;
    let d = dx + du;
    let current = controller(case, "traj_", t, dx, du)?;
    let (policy, duals) = badmm_inputs(case, t, dx, du)?;
    let aug = BadmmAugmentation::new(
        &cost(case, t, dx, du)?,
        &current,
        &policy,
        &duals,
        max_ent(case),
    )
    .map_err(err("BadmmAugmentation"))?;
    let (mut h, mut g) = (vec![0.0; t * d * d], vec![0.0; t * d]);
    aug.augment(case.input_f64("eta")?, &mut h, &mut g);
    compare("fCm", &h, &case.output("fCm")?.data, RTOL_EXACT_PASS)?;
    compare("fcv", &g, &case.output("fcv")?.data, RTOL_EXACT_PASS)
}

fn check_traj_distr_kl(case: &Case) -> Result<(), String> {
    let (t, dx, du) = sizes(case)?;
    let new = controller(case, "new_", t, dx, du)?;
    let prev = controller(case, "prev_", t, dx, du)?;
    let marginals = lfd_core::lqg::StateActionMarginals::new(
        t,
        dx,
        du,
        case.input("mu")?.data,
        case.input("sigma")?.data,
    )
    .map_err(err("marginals"))?;
    let kl = trajectory_kl(&marginals, &new, &prev).map_err(err("trajectory_kl"))?;
    compare(
        "kl_per_step",
        &kl.per_step,
        &case.output("kl_per_step")?.data,
        RTOL_EXACT_PASS,
    )?;
    compare_scalar(
        "kl_total",
        kl.total,
        case.output_f64("kl_total")?,
        RTOL_EXACT_PASS,
    )?;
    // trajectory_kl is the differences form (`traj_distr_kl_alt`); with marginals from the
    // new controller it equals both the reference's expansion (above) and its alt form.
    compare(
        "kl_alt_per_step",
        &kl.per_step,
        &case.output("kl_alt_per_step")?.data,
        RTOL_EXACT_PASS,
    )?;
    // And the marginals are the forward pass of `new` under the auxiliary dynamics.
    let aux = &case.inputs["aux_dynamics"];
    let dynamics = dynamics_from(aux, t, dx, du, true)?;
    let arr = |k: &str| {
        crate::common::Array::from_value(&aux[k])
            .map(|a| a.data)
            .map_err(|e| format!("aux_dynamics.{k}: {e}"))
    };
    let fwd = forward_pass(&new, &dynamics, &arr("x0mu")?, &arr("x0sigma")?)
        .map_err(err("forward_pass"))?;
    compare(
        "mu (forward of new)",
        &fwd.mean,
        &marginals.mean,
        RTOL_EXACT_PASS,
    )?;
    compare(
        "sigma (forward of new)",
        &fwd.covariance,
        &marginals.covariance,
        RTOL_EXACT_PASS,
    )
}

fn check_dgd(case: &Case) -> Result<(), String> {
    let (t, dx, du) = sizes(case)?;
    let prev = controller(case, "prev_", t, dx, du)?;
    let cost = cost(case, t, dx, du)?;
    let aug = TrajOptAugmentation::new(&cost, &prev, max_ent(case))
        .map_err(err("TrajOptAugmentation"))?;
    let dynamics = dynamics_from(&case.inputs, t, dx, du, true)?;
    let settings = DualSettings {
        initial_kl_multiplier: case.input_f64("eta")?,
        base_kl_step: case.input_f64("base_kl_step")?,
        step_mult: case.input_f64("step_mult")?,
        ..DualSettings::default()
    };
    let r = dual_gradient_descent(
        &dynamics,
        &case.input("x0mu")?.data,
        &case.input("x0sigma")?.data,
        &aug,
        &prev,
        &settings,
        0,
    )
    .map_err(err("dual_gradient_descent"))?;
    compare_controller(case, &r.controller, RTOL_DGD)?;
    compare_scalar("eta", r.kl_multiplier, case.output_f64("eta")?, RTOL_DGD)?;
    compare_scalar("kl_step", r.kl_step, case.output_f64("kl_step")?, RTOL_DGD)?;
    compare_scalar(
        "traj_distr_kl",
        r.kl_divergence,
        case.output_f64("traj_distr_kl")?,
        RTOL_DGD,
    )?;
    compare(
        "traj_distr_kl_per_step",
        &r.kl_per_step,
        &case.output("traj_distr_kl_per_step")?.data,
        RTOL_DGD,
    )?;
    let converged = case.outputs["converged"]
        .as_bool()
        .ok_or("outputs.converged: not a bool")?;
    if r.converged != converged {
        return Err(format!(
            "converged: {} vs reference {converged}",
            r.converged
        ));
    }
    let n_iter = case.outputs["n_dgd_iterations"]
        .as_u64()
        .ok_or("outputs.n_dgd_iterations: not an integer")?;
    if r.iterations as u64 != n_iter {
        return Err(format!(
            "n_dgd_iterations: {} vs reference {n_iter}",
            r.iterations
        ));
    }
    let warned = r.kl_divergence > r.kl_step && !r.converged;
    let ref_warnings = case.outputs["warnings"].as_array().map_or(0, |w| w.len());
    if warned as usize != ref_warnings {
        return Err(format!(
            "warnings: {} vs reference {ref_warnings}",
            warned as usize
        ));
    }
    let ref_trace = case.outputs["dgd_trace"]
        .as_array()
        .ok_or("outputs.dgd_trace: not a list")?;
    if ref_trace.len() != r.trace.len() {
        return Err(format!(
            "dgd_trace: {} entries vs reference {}",
            r.trace.len(),
            ref_trace.len()
        ));
    }
    for (i, (ours, theirs)) in r.trace.iter().zip(ref_trace).enumerate() {
        let f = |k: &str| {
            theirs[k]
                .as_f64()
                .ok_or_else(|| format!("dgd_trace[{i}].{k}: not a number"))
        };
        compare_scalar(
            &format!("dgd_trace[{i}].eta_in"),
            ours.kl_multiplier_in,
            f("eta_in")?,
            RTOL_DGD,
        )?;
        compare_scalar(
            &format!("dgd_trace[{i}].eta_after_backward"),
            ours.kl_multiplier_after_backward,
            f("eta_after_backward")?,
            RTOL_DGD,
        )?;
        compare_scalar(
            &format!("dgd_trace[{i}].kl_div"),
            ours.kl_divergence,
            f("kl_div")?,
            RTOL_DGD,
        )?;
        compare_scalar(
            &format!("dgd_trace[{i}].con"),
            ours.constraint,
            f("con")?,
            RTOL_DGD,
        )?;
        let attempts = theirs["n_backward_attempts"]
            .as_u64()
            .ok_or_else(|| format!("dgd_trace[{i}].n_backward_attempts"))?;
        if ours.backward_attempts as u64 != attempts {
            return Err(format!(
                "dgd_trace[{i}].n_backward_attempts: {} vs reference {attempts}",
                ours.backward_attempts
            ));
        }
    }
    if case.outputs.get("new_mu").is_some() {
        compare(
            "new_mu",
            &r.marginals.mean,
            &case.output("new_mu")?.data,
            RTOL_DGD,
        )?;
        compare(
            "new_sigma",
            &r.marginals.covariance,
            &case.output("new_sigma")?.data,
            RTOL_DGD,
        )?;
    }
    Ok(())
}
