//! The error type of `vlia-heads`.

/// What can go wrong building inputs or running the model.
#[derive(Debug, thiserror::Error)]
pub enum HeadsError {
    #[error(transparent)]
    Core(#[from] vlia_core::CoreError),
    #[error(transparent)]
    Backbone(#[from] vlia_backbones::BackboneError),
    #[error("{0}")]
    Invalid(String),
}

pub type Result<T, E = HeadsError> = std::result::Result<T, E>;
