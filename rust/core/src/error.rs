//! The error type of the core crate.
//!
//! Every variant carries what a user needs to fix the input: the source (file path or
//! `<string>`), the offending field or argument, and what is wrong with it. The binding crate
//! maps each variant to its own Python exception class.

use thiserror::Error;

/// Errors of the simulator core.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// A configuration value (vehicle file, suite file, override, engine argument) is invalid.
    #[error("{source_name}: field `{field}`: {msg}")]
    Config {
        /// File path, `<string>` or `<overrides>`.
        source_name: String,
        /// Dotted name of the field.
        field: String,
        /// What is wrong.
        msg: String,
    },
    /// The text is not valid TOML (or has the wrong structure).
    #[error("{source_name}: {msg}")]
    Parse {
        /// File path or `<string>`.
        source_name: String,
        /// The parser's message.
        msg: String,
    },
    /// An action or gain array is invalid.
    #[error("argument `{arg}`: {msg}")]
    Action {
        /// Argument name, e.g. `actions`.
        arg: String,
        /// What is wrong.
        msg: String,
    },
    /// The call is not valid in the current state.
    #[error("{0}")]
    State(String),
    /// Not enough memory for the request (refused before allocating anything big).
    #[error("{msg}")]
    Memory {
        /// Bytes the request needs.
        needed: u64,
        /// What needs them and what is available.
        msg: String,
    },
    /// A file could not be read.
    #[error("{path}: {msg}")]
    Io {
        /// The path.
        path: String,
        /// The operating system's message.
        msg: String,
    },
}

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// A [`Error::Config`] error.
    pub fn config(source_name: &str, field: &str, msg: impl Into<String>) -> Self {
        Error::Config { source_name: source_name.to_string(), field: field.to_string(), msg: msg.into() }
    }
    /// An [`Error::Action`] error.
    pub fn action(arg: &str, msg: impl Into<String>) -> Self {
        Error::Action { arg: arg.to_string(), msg: msg.into() }
    }
}
