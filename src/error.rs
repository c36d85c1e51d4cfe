//! The one error type of the numerical core.
//!
//! The Python bindings map `InvalidArgument` to `ValueError` and `Numerical` to
//! `lbspline_rs.NumericalError`; nothing in the core panics on user input.

use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub enum LbError {
    /// A caller-supplied argument is invalid; `name` is the argument as the user spells it.
    InvalidArgument { name: String, message: String },
    /// A computation failed numerically (singular system, divergence, ...).
    Numerical(String),
}

impl LbError {
    pub fn invalid(name: impl Into<String>, message: impl Into<String>) -> Self {
        LbError::InvalidArgument {
            name: name.into(),
            message: message.into(),
        }
    }
}

impl fmt::Display for LbError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LbError::InvalidArgument { name, message } => write!(f, "{name}: {message}"),
            LbError::Numerical(message) => write!(f, "{message}"),
        }
    }
}

impl std::error::Error for LbError {}

pub type LbResult<T> = Result<T, LbError>;
