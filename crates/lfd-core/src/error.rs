//! The error type of every public function of lfd-core.

use thiserror::Error;

/// Why an lfd-core computation refused its input or could not finish.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum LfdError {
    /// An array had the wrong number of elements or a dimension was zero.
    #[error("shape mismatch in `{what}`: expected {expected}, got {got}")]
    Shape {
        what: String,
        expected: String,
        got: String,
    },
    /// A NaN or infinite number in an input.
    #[error("non-finite value in `{what}` at flat index {index}")]
    NonFinite { what: String, index: usize },
    /// A matrix that must be symmetric positive definite is not.
    #[error("`{what}` is not symmetric positive definite{at}")]
    NotPositiveDefinite { what: String, at: String },
    /// The backward pass raised eta past its limit without making Q_uu positive definite.
    #[error(
        "backward pass failed: Q_uu not positive definite at time step {step} \
         (condition {condition}) with eta = {eta:e} past the limit {limit:e}"
    )]
    EtaLimit {
        condition: usize,
        step: usize,
        eta: f64,
        limit: f64,
    },
    /// A parameter outside its valid range.
    #[error("invalid value for `{what}`: {reason}")]
    InvalidParameter { what: String, reason: String },
    /// A file format or version problem.
    #[error("format error: {0}")]
    Format(String),
}

/// Result with [`LfdError`].
pub type Result<T> = std::result::Result<T, LfdError>;

impl LfdError {
    pub(crate) fn shape(what: &str, expected: impl ToString, got: impl ToString) -> Self {
        LfdError::Shape {
            what: what.to_string(),
            expected: expected.to_string(),
            got: got.to_string(),
        }
    }
}

/// Checks that `values` has `expected` elements, all finite.
pub fn check_finite_len(what: &str, values: &[f64], expected: usize) -> Result<()> {
    if values.len() != expected {
        return Err(LfdError::shape(what, expected, values.len()));
    }
    check_finite(what, values)
}

/// Checks that every element of `values` is finite. The test runs branch-free over chunks
/// (so that it vectorises); the first bad index is searched for only when one fails.
pub fn check_finite(what: &str, values: &[f64]) -> Result<()> {
    let all_finite = values
        .chunks(64)
        .all(|chunk| chunk.iter().fold(true, |ok, v| ok & v.is_finite()));
    if all_finite {
        return Ok(());
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(LfdError::NonFinite {
            what: what.to_string(),
            index,
        }),
        None => Ok(()),
    }
}
