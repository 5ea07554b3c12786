//! [`PolicyError`]: why the policy network could not be built, restored or trained.

/// Why the policy network could not be built, restored or trained.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// The network or its data are not what was expected.
    #[error("{0}")]
    Invalid(String),
    /// libtorch failed.
    #[cfg(feature = "libtorch")]
    #[error("{context}: {source}")]
    Torch {
        context: &'static str,
        #[source]
        source: tch::TchError,
    },
}
