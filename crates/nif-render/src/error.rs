//! The one error type of `nif-render`, with its `Result` alias.

/// Everything that can go wrong rendering.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The scene, camera or settings cannot be rendered.
    #[error(transparent)]
    Core(#[from] nif_core::Error),
    /// Settings that make no sense (zero LoD levels, κ outside (0, 1], …).
    #[error("invalid render settings: {0}")]
    InvalidSettings(String),
    /// No GPU adapter could be found.
    #[error(
        "no GPU adapter found ({0}); install a Vulkan driver (on Debian/Ubuntu: \
         `apt-get install mesa-vulkan-drivers libvulkan1` for lavapipe) or use `--backend cpu`"
    )]
    NoAdapter(String),
    /// A GPU error: device creation, shader compilation (naming the network shape), a lost device.
    #[error("GPU: {0}")]
    Gpu(String),
    /// A backend that this build does not include.
    #[error(
        "the {0} backend is not compiled into this build (rebuild with \
         `cargo build --release -p nif-cli --features {0}`)"
    )]
    NotCompiled(&'static str),
    /// Writing an output file failed.
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
}

/// `Result` with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
