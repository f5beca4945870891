//! Image outputs (being written by a helper; placeholder so the crate builds).

/// Errors writing outputs.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// Placeholder.
    #[error("output error: {0}")]
    Other(String),
}
