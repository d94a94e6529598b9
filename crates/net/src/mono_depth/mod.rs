//! The learned camera depth: a small monocular depth network trained on the simulator's RGB
//! and ground-truth depth (`unicalib train-depth`), so that calibration runs end to end from
//! pixels (image -> depth -> UniCalib network -> PnP) with no estimator outside the project
//! (`--camera-depth learned`). One module per idea:
//!
//! - [`config`]: the network's size and its training schedule, one flat struct;
//! - [`model`]: a U-Net (five strided encoder levels, a decoder to half resolution) that
//!   predicts log depth for a canonical camera and a sky logit;
//! - [`data`]: frames at the network's input size, batches with seeded augmentation;
//! - [`loss`]: scale-invariant log loss, gradient matching and the sky's cross-entropy;
//! - [`train`]: the trainer (AdamW + one-cycle, validation, atomic checkpoints that resume);
//! - [`infer`]: depth maps at the camera's resolution, as a `CameraDepth` source.
//!
//! **Metric depth across cameras.** A network that sees images of many focal lengths cannot
//! tell metric depth from the image alone (a near object through a short lens looks like a
//! far one through a long lens). As Metric3D does, it predicts depth for a canonical focal
//! length ([`MonoDepthConfig::canonical_focal_px`], at the input size) and the depth for the
//! real camera is that times `f / f_canonical`, with `f` the camera's focal length scaled to
//! the input size.
pub mod config;
pub mod data;
pub mod infer;
pub mod loss;
pub mod model;
pub mod train;

pub use config::MonoDepthConfig;
pub use infer::LearnedDepth;
pub use model::MonoDepthNet;
