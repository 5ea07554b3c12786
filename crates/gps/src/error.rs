//! Why an outer iteration stopped, with the cause kept as the error's source.

use thiserror::Error;

/// An error of the environment `E`, of the numerics, or of the policy learner `L`; each
/// names where in the iteration it happened.
#[derive(Debug, Error)]
pub enum GpsError<E, L>
where
    E: std::error::Error + 'static,
    L: std::error::Error + 'static,
{
    /// A rollout failed; `context` names the rollout (whose policy, which condition).
    #[error("{context}: {source}")]
    Environment {
        context: String,
        #[source]
        source: E,
    },
    /// A numerical step failed; `context` names the step and the condition.
    #[error("{context}: {source}")]
    Numerics {
        context: String,
        #[source]
        source: lfd_core::LfdError,
    },
    /// The policy update failed.
    #[error(transparent)]
    Learner(L),
}

/// A closure for `map_err` that wraps a numerical error with its context.
pub(crate) fn numerics<E, L>(
    context: impl Into<String>,
) -> impl FnOnce(lfd_core::LfdError) -> GpsError<E, L>
where
    E: std::error::Error + 'static,
    L: std::error::Error + 'static,
{
    let context = context.into();
    move |source| GpsError::Numerics { context, source }
}
