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
