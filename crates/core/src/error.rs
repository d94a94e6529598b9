//! Typed errors of the library. The binary wraps them in `anyhow` and prints the chain.
use std::path::PathBuf;

/// Errors from sensor models and rig configuration.
#[derive(Debug, thiserror::Error)]
pub enum SensorError {
    #[error("invalid camera: {0}")]
    Camera(String),
    #[error("invalid LiDAR: {0}")]
    Lidar(String),
    #[error("invalid rig: {0}")]
    Rig(String),
    #[error("unknown LiDAR preset {0:?} (known: hdl64e, hdl32e, vlp16)")]
    UnknownPreset(String),
}

/// Errors from reading or writing files.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {reason}")]
    Format { path: PathBuf, reason: String },
    #[error("{path}, line {line}: {reason}")]
    Line {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error("{path}: image error: {source}")]
    Image {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    #[error("{path}: EXR error: {reason}")]
    Exr { path: PathBuf, reason: String },
}

impl IoError {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        IoError::Io {
            path: path.into(),
            source,
        }
    }
    pub fn format(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        IoError::Format {
            path: path.into(),
            reason: reason.into(),
        }
    }
}
