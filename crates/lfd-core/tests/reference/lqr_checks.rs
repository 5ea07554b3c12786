use crate::common::Check;

/// The case kinds this module checks, with their check functions.
pub fn checks() -> Vec<(&'static str, Check)> {
    vec![]
}
