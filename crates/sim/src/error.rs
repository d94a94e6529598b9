//! Typed errors of the simulator. The binary wraps them in `anyhow` and prints the chain.
use std::path::PathBuf;

/// Errors from loading or building a scene.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("cannot read glTF file {path}")]
    Read {
        path: PathBuf,
        #[source]
        source: gltf::Error,
    },
    #[error("glTF buffer {index} of {path}: {reason}")]
    Buffer {
        path: PathBuf,
        index: usize,
        reason: String,
    },
    #[error("glTF accessor {accessor} (mesh {mesh:?}): {reason}")]
    Accessor {
        accessor: usize,
        mesh: Option<String>,
        reason: String,
    },
    #[error("animation {animation}, channel {channel}: {reason}")]
    Animation {
        animation: usize,
        channel: usize,
        reason: String,
    },
    #[error("node {node}: {reason}")]
    Node { node: usize, reason: String },
    #[error("skinned mesh {mesh}: {reason}")]
    Skin { mesh: usize, reason: String },
    #[error("scene {path} has no triangle geometry")]
    Empty { path: PathBuf },
    #[error("scene has no node named {name:?}")]
    MissingNode { name: String },
}
