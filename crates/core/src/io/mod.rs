//! File formats. Every writer goes through [`atomic`], so no half-written file is left behind.
pub mod atomic;
pub mod calib_out;
pub mod export;
pub mod frame;
pub mod images;
pub mod kitti;
pub mod point_meta;
pub mod safetensors;
pub mod sequence;

/// A text file of at most `max_bytes`, its size checked before it is read: a JSON or TOML file
/// the size of a disk image is a wrong path, not something to allocate for.
pub fn read_text_bounded(
    path: &std::path::Path,
    max_bytes: u64,
) -> Result<String, crate::error::IoError> {
    use crate::error::IoError;
    let len = std::fs::metadata(path)
        .map_err(|e| IoError::io(path, e))?
        .len();
    if len > max_bytes {
        return Err(IoError::format(
            path,
            format!("{len} bytes: beyond the {max_bytes} such a file may hold"),
        ));
    }
    std::fs::read_to_string(path).map_err(|e| IoError::io(path, e))
}
