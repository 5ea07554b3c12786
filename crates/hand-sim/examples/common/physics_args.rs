//! The physics overrides the hand-sim examples take on the command line, to measure a
//! candidate setting: `--dt S` (the physics time step) and `--iterations N` (rapier's solver
//! iterations per step).

use hand_sim::HandParams;

/// `HandParams::default()` with the `--dt` and `--iterations` overrides.
#[allow(dead_code)]
pub fn params_from_args() -> Result<HandParams, Box<dyn std::error::Error>> {
    params_and_flags(&[]).map(|(params, _)| params)
}

/// Like [`params_from_args`], also accepting the value-less `flags` an example has; returns
/// the ones given.
pub fn params_and_flags(
    flags: &[&str],
) -> Result<(HandParams, Vec<String>), Box<dyn std::error::Error>> {
    let mut params = HandParams::default();
    let mut given = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        if flags.contains(&arg.as_str()) {
            given.push(arg);
            continue;
        }
        let value = args.next().ok_or(format!("{arg} needs a value"))?;
        match arg.as_str() {
            "--dt" => params.physics_dt_s = value.parse()?,
            "--iterations" => params.solver_iterations = value.parse()?,
            _ => return Err(format!("unknown argument {arg}").into()),
        }
    }
    Ok((params, given))
}
