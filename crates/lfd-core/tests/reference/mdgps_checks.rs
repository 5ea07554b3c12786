//! Reference checks of mirror-descent GPS (`AlgorithmMDGPS` of cbfinn/gps): the C-step's
//! cost terms, its η search against the policy linearisation, and the step-size rule. The
//! cases live in this repository (`tests/reference/mdgps/`), written by
//! `scripts/gen_mdgps_reference.py` from the reference's own code.

use crate::common::{compare, compare_scalar, Array, Case, Check, RTOL_DGD, RTOL_EXACT_PASS};
use crate::lqr_checks::{compare_controller, dynamics_from, sizes};
use lfd_core::lqg::{dual_gradient_descent, CostAugmentation, DualSettings, TrajOptAugmentation};
use lfd_core::mdgps::{laplace_total_cost, next_step_mult, step_ratio, CostEstimates, StepRule};
use lfd_core::{LinearGaussianController, QuadraticCost};
use serde_json::Value;

/// The case kinds this module checks, with their check functions.
pub fn checks() -> Vec<(&'static str, Check)> {
    vec![
        ("mdgps_compute_costs", check_compute_costs as Check),
        ("mdgps_dgd", check_dgd),
        ("mdgps_stepadjust", check_stepadjust),
    ]
}

fn array(v: &Value, key: &str) -> Result<Vec<f64>, String> {
    Array::from_value(&v[key])
        .map(|a| a.data)
        .map_err(|e| format!("{key}: {e}"))
}

fn err<E: std::fmt::Display>(what: &str) -> impl Fn(E) -> String + '_ {
    move |e| format!("{what}: {e}")
}

/// The policy linearisation (`{prefix}pol_K`, `pol_k`, `pol_S`) of `v`.
fn linearisation(
    v: &Value,
    prefix: &str,
    (t, dx, du): (usize, usize, usize),
) -> Result<LinearGaussianController, String> {
    let get = |name: &str| array(v, &format!("{prefix}{name}"));
    LinearGaussianController::new(t, dx, du, get("pol_K")?, get("pol_k")?, get("pol_S")?)
        .map_err(err("policy linearisation"))
}

/// The quadratic cost `{prefix}Cm`, `cv` and (if present) `cc` of `v`.
fn cost(
    v: &Value,
    prefix: &str,
    (t, dx, du): (usize, usize, usize),
) -> Result<QuadraticCost, String> {
    let key = format!("{prefix}cc");
    let constant = if v.get(&key).is_some() {
        array(v, &key)?
    } else {
        vec![0.0; t]
    };
    let (h, g) = (
        array(v, &format!("{prefix}Cm"))?,
        array(v, &format!("{prefix}cv"))?,
    );
    QuadraticCost::new(t, dx, du, h, g, constant).map_err(err("cost"))
}

/// `compute_costs` is the trajectory-optimisation augmentation anchored at the policy
/// linearisation, with and without the maximum-entropy weight.
fn check_compute_costs(case: &Case) -> Result<(), String> {
    let dims = sizes(case)?;
    let (t, dx, du) = dims;
    let d = dx + du;
    let policy = linearisation(&case.inputs, "", dims)?;
    let cost = cost(&case.inputs, "", dims)?;
    let eta = case.input_f64("eta")?;
    for (me, suffix) in [(0.0, ""), (0.3, "_me")] {
        let aug = TrajOptAugmentation::new(&cost, &policy, me).map_err(err("augmentation"))?;
        let (mut h, mut g) = (vec![0.0; t * d * d], vec![0.0; t * d]);
        aug.augment(eta, &mut h, &mut g);
        let key = |k: &str| format!("{k}{suffix}");
        compare(
            &key("fCm"),
            &h,
            &case.output(&key("fCm"))?.data,
            RTOL_EXACT_PASS,
        )?;
        compare(
            &key("fcv"),
            &g,
            &case.output(&key("fcv"))?.data,
            RTOL_EXACT_PASS,
        )?;
        for s in 0..t {
            if aug.value_multiplier(eta, s) != 1.0 {
                return Err(format!("value multiplier at step {s} is not 1"));
            }
        }
    }
    Ok(())
}

/// The η search of the C-step: KL bound and augmentation both to the policy linearisation.
fn check_dgd(case: &Case) -> Result<(), String> {
    let dims = sizes(case)?;
    let (t, dx, du) = dims;
    let policy = linearisation(&case.inputs, "", dims)?;
    let cost = cost(&case.inputs, "", dims)?;
    let aug = TrajOptAugmentation::new(&cost, &policy, 0.0).map_err(err("augmentation"))?;
    let dynamics = dynamics_from(&case.inputs, t, dx, du, true)?;
    let settings = DualSettings {
        initial_kl_multiplier: case.input_f64("eta")?,
        base_kl_step: case.input_f64("base_kl_step")?,
        step_mult: case.input_f64("step_mult")?,
        ..DualSettings::default()
    };
    let x0 = (case.input("x0mu")?.data, case.input("x0sigma")?.data);
    let r = dual_gradient_descent(&dynamics, &x0.0, &x0.1, &aug, &policy, &settings, 0)
        .map_err(err("dual_gradient_descent"))?;
    compare_controller(case, &r.controller, RTOL_DGD)?;
    compare_scalar("eta", r.kl_multiplier, case.output_f64("eta")?, RTOL_DGD)?;
    compare_scalar("kl_step", r.kl_step, case.output_f64("kl_step")?, RTOL_DGD)?;
    let kl = case.output_f64("traj_distr_kl")?;
    compare_scalar("traj_distr_kl", r.kl_divergence, kl, RTOL_DGD)?;
    let per_step = case.output("traj_distr_kl_per_step")?.data;
    compare(
        "traj_distr_kl_per_step",
        &r.kl_per_step,
        &per_step,
        RTOL_DGD,
    )?;
    match case.outputs["converged"].as_bool() {
        Some(c) if c == r.converged => Ok(()),
        Some(c) => Err(format!("converged: {} vs reference {c}", r.converged)),
        None => Err("outputs.converged: not a bool".into()),
    }
}

/// One condition's estimates from its recorded models, linearisations and sample costs.
fn estimates(c: &Value, dims: (usize, usize, usize)) -> Result<CostEstimates, String> {
    let (t, dx, du) = dims;
    let laplace = |controller: &LinearGaussianController, when: &str| {
        let dynamics = dynamics_from(&prefixed(c, when), t, dx, du, true)?;
        let x0 = (
            array(c, &format!("{when}_x0mu"))?,
            array(c, &format!("{when}_x0sigma"))?,
        );
        let cost = cost(c, &format!("{when}_"), dims)?;
        laplace_total_cost(controller, &dynamics, &x0.0, &x0.1, &cost)
            .map_err(err("laplace_total_cost"))
    };
    // The mean over samples of each sample's total cost: cs is [N, T].
    let mc = |when: &str| -> Result<f64, String> {
        let cs = Array::from_value(&c[format!("{when}_cs")]).map_err(err("cs"))?;
        Ok(cs.data.iter().sum::<f64>() / cs.shape[0] as f64)
    };
    let new = LinearGaussianController::new(
        t,
        dx,
        du,
        array(c, "new_K")?,
        array(c, "new_k")?,
        array(c, "new_pol_covar")?,
    )
    .map_err(err("previous C-step controller"))?;
    Ok(CostEstimates {
        previous_laplace: laplace(&linearisation(c, "prev_", dims)?, "prev")?,
        previous_mc: mc("prev")?,
        predicted: laplace(&new, "prev")?,
        current_laplace: laplace(&linearisation(c, "cur_", dims)?, "cur")?,
        current_mc: mc("cur")?,
    })
}

/// The keys `{when}_Fm`, `fv`, `dyn_covar` of `c` without their prefix.
fn prefixed(c: &Value, when: &str) -> Value {
    let mut out = serde_json::Map::new();
    for key in ["Fm", "fv", "dyn_covar"] {
        out.insert(key.into(), c[format!("{when}_{key}")].clone());
    }
    Value::Object(out)
}

/// Reads one cost estimate of a condition.
type Field = fn(&CostEstimates) -> f64;

/// `_stepadjust`: the estimates per condition, then one ratio for all conditions.
fn check_stepadjust(case: &Case) -> Result<(), String> {
    let dims = sizes(case)?;
    let rule = match case.inputs["step_rule"].as_str() {
        Some("laplace") => StepRule::Laplace,
        Some("mc") => StepRule::MonteCarlo,
        other => return Err(format!("inputs.step_rule: {other:?}")),
    };
    let conditions = case.inputs["conditions"]
        .as_array()
        .ok_or("inputs.conditions: not an array")?;
    let all: Vec<CostEstimates> = conditions
        .iter()
        .map(|c| estimates(c, dims))
        .collect::<Result<_, _>>()?;
    let reference = &case.outputs["estimates"];
    let fields: [(&str, Field); 5] = [
        ("prev_laplace", |e| e.previous_laplace),
        ("prev_predicted", |e| e.predicted),
        ("cur_laplace", |e| e.current_laplace),
        ("prev_mc", |e| e.previous_mc),
        ("cur_mc", |e| e.current_mc),
    ];
    for (key, field) in fields {
        let ours: Vec<f64> = all.iter().map(field).collect();
        compare(key, &ours, &array(reference, key)?, RTOL_EXACT_PASS)?;
    }
    let ratio = step_ratio(&all, rule).map_err(err("step_ratio"))?;
    compare_scalar("ratio", ratio, case.output_f64("ratio")?, RTOL_EXACT_PASS)?;
    let (min, max) = (
        case.input_f64("min_step_mult")?,
        case.input_f64("max_step_mult")?,
    );
    let before = array(&case.inputs, "step_mult")?;
    let after: Vec<f64> = before
        .iter()
        .map(|&s| next_step_mult(ratio, s, min, max))
        .collect();
    compare(
        "step_mult",
        &after,
        &case.output("step_mult")?.data,
        RTOL_EXACT_PASS,
    )
}
