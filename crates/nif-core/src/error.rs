//! The one error type of `nif-core`, with its `Result` alias.

use std::path::PathBuf;

/// Everything that can go wrong in `nif-core`: building networks, reading weight files, building
/// scenes. Every variant names the problem in words a user can act on.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A network shape or parameter budget that cannot be built.
    #[error("invalid network: {0}")]
    InvalidNetwork(String),
    /// A parameter budget too small for even the narrowest network of the requested depth.
    #[error(
        "a budget of {budget} parameters is too small: the smallest {what} needs {needed} \
         (lower the compression ratio)"
    )]
    BudgetTooSmall {
        /// Which network was being sized.
        what: &'static str,
        /// The parameter budget that was asked for.
        budget: usize,
        /// The parameters the narrowest network needs.
        needed: usize,
    },
    /// A scene that cannot be rendered as asked.
    #[error("invalid scene: {0}")]
    InvalidScene(String),
    /// A camera that cannot produce rays.
    #[error("invalid camera: {0}")]
    InvalidCamera(String),
    /// A weight file that is not what `docs/DESIGN.md` says it must be.
    #[error("{path}: {problem}")]
    BadWeightFile {
        /// The file that was being read (or `<memory>`).
        path: PathBuf,
        /// What is wrong with it.
        problem: String,
    },
    /// An I/O error, with the path it happened on.
    #[error("{path}: {error}")]
    Io {
        /// The file that was being read or written.
        path: PathBuf,
        /// The underlying error (in the message, so not also its `source`: an error chain
        /// printed whole would say it twice).
        error: std::io::Error,
    },
}

/// `Result` with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
