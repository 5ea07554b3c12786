//! Loading a task's demonstrations for training: resolve each configured path, parse and
//! validate it against the task's state layout and horizon.

use lfd_core::{Demo, StateLayout};
use std::path::{Path, PathBuf};

use crate::error::RunError;

/// The project root (where the shipped `demos/` live), for paths not found from the
/// working directory.
fn project_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `file` as given if it exists, else relative to the project root.
pub fn resolve(file: &str) -> PathBuf {
    let direct = PathBuf::from(file);
    if direct.exists() || direct.is_absolute() {
        return direct;
    }
    let shipped = project_root().join(file);
    if shipped.exists() {
        shipped
    } else {
        direct
    }
}

/// Loads and validates the configured demonstrations for `task`.
pub fn load_demos(
    files: &[String],
    task: hand_sim::Task,
    layout: &StateLayout,
    horizon: usize,
) -> Result<Vec<Demo>, RunError> {
    files
        .iter()
        .map(|file| {
            let path = resolve(file);
            let demo = mocap::read_demo(&path)?;
            if demo.task != task.name() {
                return Err(RunError::file(
                    &path,
                    format!(
                        "field `task`: the demonstration is for task `{}`, training is for `{task}`",
                        demo.task
                    ),
                ));
            }
            demo.validate(Some(layout))
                .map_err(|e| RunError::file(&path, e))?;
            if demo.horizon() != horizon {
                return Err(RunError::file(
                    &path,
                    format!(
                        "field `positions`: {} steps, but task `{task}` has horizon {horizon}",
                        demo.horizon()
                    ),
                ));
            }
            Ok(demo)
        })
        .collect()
}
