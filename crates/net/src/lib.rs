//! # unicalib-net
//!
//! The UniCalib network in tch (paper sections 3.3 and 3.4), one module per idea:
//!
//! - [`extractor`]: the ResNet-FPN depth encoders (unified feature encoder, context encoder);
//! - [`reliability`]: the reliability map from the sparse LiDAR depth;
//! - [`corr`]: the all-pairs correlation pyramid and its lookups;
//! - [`update`]: motion encoder, ConvNeXt refinement, flow / distribution and mask heads;
//! - [`model`]: the whole network; its forward pass returns every iteration's prediction;
//! - [`loss`]: PWSF, L1, Laplace NLL and the Laplace mixture, over iterations;
//! - [`metrics`]: EPE / 1px / 3px, shared by trainer and evaluator;
//! - [`data`]: samples from rendered frames (perturbation, depth generation, crop, flip);
//! - [`optim`], [`checkpoint`], [`train`]: AdamW + one-cycle, atomic strict checkpoints, the
//!   trainer; [`infer`]: flow from the network into PnP, and the evaluation protocol.
//!
//! The flow is defined on the LiDAR depth image under T_init: at a LiDAR pixel p the network
//! predicts where p's point appears in the camera depth (`p + mu(p)`), as in the paper.
//!
//! Training comes in stages, one config each (`configs/cpu.toml`, then `cpu-fine.toml`,
//! `cpu-finer.toml`, `cpu-finest.toml` and `cpu-polish.toml`, each started from the previous stage's weights with `train --init` and
//! trained on the smaller residuals the previous stage leaves; `cpu-polish-mix.toml` trains
//! the fifth again with the mixture's uncertainty head alive, `cpu-polish-wide.toml` once more
//! on the whole width of the frame; the `-variety` configs fine-tune a stage on two LiDAR
//! models). Inference runs them as a
//! cascade ([`infer::calibrate_frame`]: pass i re-projects the LiDAR with the estimate so far
//! and runs network i), because one network's flow error has a floor of a few pixels that
//! hides the small parallax translation produces; a network that only ever sees small
//! residuals learns them better. [`infer::calibrate_frames`] calibrates several frames of one
//! rig together (one PnP over all their matches per pass). Each stage prepares its input at
//! its own config's resolution ([`data::FrameData`] is kept at full resolution), all looking
//! at the first stage's window ([`infer::stage_views`]), so a cascade can end with a stage
//! that sees the half-resolution stages' 960x320 window at full resolution (`cpu-full`); a
//! stage trained on a larger window looks at its own (`cpu-polish-wide`, the whole width).
//! A pass can also look at one frame more than once ([`infer::TestViews`]: the window's mirror
//! image, flipped back and averaged; two windows at the image's edges, for the whole width),
//! always at the trained input size, all looks' matches in one PnP ([`infer::view_matches`]).
pub mod cascade;
pub mod checkpoint;
pub mod config;
pub mod corr;
pub mod data;
pub mod error;
pub mod extractor;
pub mod infer;
pub mod loss;
pub mod metrics;
pub mod model;
pub mod optim;
pub mod reliability;
pub mod train;
pub mod update;

pub use config::StageConfig;
pub use error::NetError;
pub use model::{NetInput, Prediction, UniCalibNet};

/// Whether this process has libtorch's CUDA library loaded (a `make build-cuda` binary), read
/// from the process's own memory map: libtorch itself has no query that answers it without a
/// GPU (`tch::Cuda::is_available` is false both without the library and without a device).
pub fn libtorch_has_cuda_library() -> bool {
    std::fs::read_to_string("/proc/self/maps")
        .map(|maps| maps.contains("libtorch_cuda.so"))
        .unwrap_or(false)
}

/// A tensor op through libtorch, to check that the native libraries load (used by tests and
/// `unicalib doctor`).
pub fn libtorch_check() -> Result<f64, tch::TchError> {
    let a = tch::Tensor::from_slice(&[1.0f32, 2.0, 3.0, 4.0]).reshape([2, 2]);
    let b = a.f_matmul(&a.f_transpose(0, 1)?)?;
    b.f_sum(tch::Kind::Double)?.f_double_value(&[])
}

#[cfg(test)]
mod tests {
    #[test]
    fn libtorch_runs_a_tensor_op() {
        // [[1,2],[3,4]] x its transpose = [[5,11],[11,25]]: sum 52.
        assert_eq!(super::libtorch_check().unwrap(), 52.0);
    }
}
