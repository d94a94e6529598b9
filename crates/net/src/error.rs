//! Typed errors of the network crate.
use std::path::PathBuf;
use unicalib_core::error::IoError;

/// Errors from the network: configs, checkpoints, training data, libtorch.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    #[error("config {origin}: {reason}")]
    Config { origin: String, reason: String },
    #[error("checkpoint {path}: {reason}")]
    Checkpoint { path: PathBuf, reason: String },
    #[error("training data: {0}")]
    Data(String),
    #[error("network cascade: {0}")]
    Cascade(String),
    #[error("input shape: expected {expected}, got {actual}")]
    Shape { expected: String, actual: String },
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Frame(#[from] unicalib_calib::frame::FrameError),
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}
