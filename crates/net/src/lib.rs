//! # unicalib-net
//!
//! The UniCalib network in tch (paper sections 3.3 and 3.4), one module per idea:
//!
//! - [`extractor`]: the ResNet-FPN depth encoders (unified feature encoder, context encoder);
//! - [`reliability`]: the reliability map from the sparse LiDAR depth;
//! - [`corr`]: the all-pairs correlation pyramid and its lookups;
//! - [`update`]: motion encoder, ConvNeXt refinement, flow / distribution and mask heads;
//! - [`model`]: the whole network; its forward pass returns every iteration's prediction;
//! - [`mono_depth`]: the learned camera depth, a monocular depth network of its own (model,
//!   data, loss, trainer, inference), for calibration from pixels alone;
//! - [`loss`]: PWSF, L1, Laplace NLL and the Laplace mixture, over iterations;
//! - [`metrics`]: EPE / 1px / 3px, shared by trainer and evaluator;
//! - [`data`]: training frames from rendered datasets, samples stacked into tensors (the
//!   samples themselves are `unicalib_calib::sample`'s);
//! - [`optim`], [`checkpoint`], [`train`]: AdamW + one-cycle, atomic strict checkpoints, the
//!   trainer; [`config`]: one stage's config; [`cascade`]: the cascade as data;
//!   [`infer`]: the cascade as a flow source of `unicalib_calib::pipeline`.
//!
//! It depends on `unicalib-core`, `unicalib-calib` (frames, samples, the pipeline) and
//! `unicalib-sim` (the datasets it trains on), and links libtorch.
//!
//! The flow is defined on the LiDAR depth image under T_init: at a LiDAR pixel p the network
//! predicts where p's point appears in the camera depth (`p + mu(p)`), as in the paper.
//!
//! Training comes in stages, one config each (`configs/*.toml`; the chain is
//! `tools/train-cascade.sh`): each stage starts from the previous stage's weights
//! (`train --init`) and trains on the smaller residuals the previous one leaves. Inference
//! runs them as a cascade ([`infer::CascadeFlow`]: pass i re-projects the LiDAR with the
//! estimate so far and runs network i), because one network's flow error has a floor of
//! about a pixel that hides the small parallax translation produces; a network that only ever
//! sees small residuals learns them better. Each stage prepares its input at its own config's
//! resolution (the frame is kept at full resolution), all looking at the first stage's window
//! ([`infer::stage_views`]), so a cascade can end with a stage that sees the half-resolution
//! stages' 960x320 window at full resolution (`cpu-full`); a stage trained on a larger window
//! looks at its own (`cpu-polish-wide`, the whole width). A pass can also look at one frame
//! more than once ([`infer::TestViews`]: the window's mirror image, flipped back and averaged;
//! two windows at the image's edges), always at the trained input size, all looks' matches in
//! one PnP ([`infer::view_matches`]).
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
pub mod mono_depth;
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

/// Holds libtorch's one global generator for the caller. Training seeds it and draws a new
/// network's initial weights from it, and building any network (to load weights into) draws
/// from it too: where two of these run at once in one process (the test harness's threads),
/// each holds this guard around its seeding and building so that a seeded run's draws stay its
/// own. Nothing else in this crate draws from the generator.
pub fn torch_rng() -> std::sync::MutexGuard<'static, ()> {
    static GENERATOR: std::sync::Mutex<()> = std::sync::Mutex::new(());
    GENERATOR.lock().unwrap_or_else(|e| e.into_inner())
}

#[cfg(test)]
mod tests {
    #[test]
    fn libtorch_runs_a_tensor_op() {
        // [[1,2],[3,4]] x its transpose = [[5,11],[11,25]]: sum 52.
        assert_eq!(super::libtorch_check().unwrap(), 52.0);
    }
}
