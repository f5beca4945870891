//! The one error type of `nif-eval`, with its `Result` alias.

use std::path::PathBuf;

/// Everything that can go wrong measuring a scene against its source. Errors of the crates below
/// pass through unchanged, so a message reads the same wherever it comes from.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Input that is readable but unusable: no finite sample, a surface with no area, a budget
    /// nothing fits in, an unknown method.
    #[error("{0}")]
    BadInput(String),
    /// The source dataset could not be read.
    #[error("reading the source {}", path.display())]
    Source {
        /// The source file.
        path: PathBuf,
        /// Why.
        source: nif_train::Error,
    },
    /// A dataset could not be read.
    #[error("reading {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: nif_train::Error,
    },
    /// A folder for the saved renders could not be created.
    #[error("creating {}", path.display())]
    CreateDir {
        /// The folder.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A saved render could not be written.
    #[error("writing {}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: nif_render::output::OutputError,
    },
    /// An error from `nif-core` (an invalid scene).
    #[error(transparent)]
    Core(#[from] nif_core::Error),
    /// An error from `nif-train` (reading data, boundary extraction, SDF sampling).
    #[error(transparent)]
    Train(#[from] nif_train::Error),
    /// An error from `nif-render` (a camera or render settings that cannot be rendered).
    #[error(transparent)]
    Render(#[from] nif_render::Error),
}

/// `Result` with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
