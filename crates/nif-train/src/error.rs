//! The one error type of `nif-train`, with its `Result` alias.

use std::path::PathBuf;

/// Everything that can go wrong turning a dataset into networks. Each variant says what is wrong
/// and, where it helps, what to do about it.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An I/O error, with the path it happened on.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error (in the message, so not also its `source`: an error chain
        /// printed whole would say it twice).
        error: std::io::Error,
    },
    /// A file whose format nif does not read.
    #[error("{path}: unknown format ({hint})")]
    UnknownFormat {
        /// The file.
        path: PathBuf,
        /// What was expected instead.
        hint: String,
    },
    /// A file that claims a known format but cannot be parsed.
    #[error("{path}: {problem}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// The requested array is not in the file.
    #[error("{path}: no point array named {field:?} (available: {})", available.join(", "))]
    MissingField {
        /// The file.
        path: PathBuf,
        /// The name asked for.
        field: String,
        /// The arrays the file has.
        available: Vec<String>,
    },
    /// Input that is readable but unusable (wrong dims, empty mesh, no faces, …).
    #[error("{0}")]
    BadInput(String),
    /// NaN or Inf samples, which are an error unless the user asks to drop them.
    #[error(
        "{count} of {total} samples are NaN or Inf (first at index {first_index}, point \
         {first_point:?}); pass --drop-nonfinite to drop them"
    )]
    NonFinite {
        /// How many samples are not finite.
        count: usize,
        /// Samples in all.
        total: usize,
        /// Index of the first one.
        first_index: usize,
        /// Its point, world coordinates.
        first_point: [f32; 3],
    },
    /// Training could not proceed (diverged, bad settings).
    #[error("training: {0}")]
    Training(String),
    /// An error from `nif-core` (network sizing, weight files).
    #[error(transparent)]
    Core(#[from] nif_core::Error),
}

/// `Result` with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
