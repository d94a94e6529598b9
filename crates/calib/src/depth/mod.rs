//! Depth generation (paper section 3.2): LiDAR projection, depth completion, camera depth, and
//! the normalisation the network sees.
pub mod alignment;
pub mod camera_depth;
pub mod completion;
pub mod deskew;
pub mod guided;
pub mod metrics;
pub mod projection;

/// The authors' network input encoding: log(clamp(d, 0, 100) + 1) / log(101), scaled to
/// [-1, 1]. Invalid (0) depth maps to -1.
#[inline]
pub fn normalize_log_depth(d: f32) -> f32 {
    let d = if d.is_finite() {
        d.clamp(0.0, 100.0)
    } else {
        0.0
    };
    2.0 * (d + 1.0).ln() / 101f32.ln() - 1.0
}
