//! One module per command (`render.rs` holds the simulator's four: render, demo, overlay,
//! export); `networks.rs` loads a cascade for the commands that run one.
pub mod bench;
pub mod calibrate;
pub mod camera;
pub mod compare;
pub mod confidence;
pub mod dataset;
pub mod depth;
pub mod doctor;
pub mod eval;
pub mod lidar;
pub mod networks;
pub mod render;
pub mod scene;
pub mod selftest;
pub mod train;
pub mod train_depth;
