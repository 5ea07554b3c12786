//! clap parsers for the typed values of the other crates: clap is gps-cli's dependency only,
//! so hand-sim's `Task` cannot derive clap's `ValueEnum`; these parsers list the valid names
//! in `--help` and in the error for any other.

use clap::builder::{PossibleValuesParser, TypedValueParser};
use hand_sim::Task;

/// `--task valve|abacus|bottle`.
pub fn task() -> impl TypedValueParser<Value = Task> {
    PossibleValuesParser::new(Task::ALL.map(Task::name))
        .map(|name| Task::from_name(&name).expect("clap checked the name against Task::ALL"))
}
