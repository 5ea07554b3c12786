//! The physics overrides the hand-sim examples take on the command line, to measure a
//! candidate setting: `--dt S` (the physics time step) and `--iterations N` (rapier's solver
//! iterations per step).

use hand_sim::HandParams;

/// `HandParams::default()` with the `--dt` and `--iterations` overrides.
pub fn params_from_args() -> Result<HandParams, Box<dyn std::error::Error>> {
    let mut params = HandParams::default();
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        let value = args.next().ok_or(format!("{arg} needs a value"))?;
        match arg.as_str() {
            "--dt" => params.physics_dt_s = value.parse()?,
            "--iterations" => params.solver_iterations = value.parse()?,
            _ => return Err(format!("unknown argument {arg}").into()),
        }
    }
    Ok(params)
}
