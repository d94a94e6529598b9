//! Geometry shared by the simulator and the calibration pipeline.
pub mod se3;
pub use se3::Se3;
