//! Training data: the frames of rendered datasets ([`load_frames`]) and samples stacked into
//! tensors ([`collate`]). Frames and samples themselves are `unicalib_calib`'s
//! ([`unicalib_calib::frame`], [`unicalib_calib::sample`]).
use super::model::NetInput;
use std::path::{Path, PathBuf};
use tch::Tensor;
use unicalib_calib::depth::guided::GuidedBoundaries;
use unicalib_calib::frame::CalibFrame;
use unicalib_calib::sample::Sample;
use unicalib_core::io::sequence::SequenceLayout;

/// Every frame of every sequence under `dir` (a dataset or one sequence), at most
/// `max_per_sequence` per sequence (evenly spaced), for training: without their sweeps'
/// motion ([`CalibFrame::sweep`]); guided by their images with `guided`
/// ([`unicalib_calib::sample::DataConfig::guided_boundaries`]).
pub fn load_frames(
    dir: &Path,
    max_per_sequence: Option<u32>,
    guided: Option<GuidedBoundaries>,
    mut progress: impl FnMut(usize, usize),
) -> anyhow::Result<Vec<CalibFrame>> {
    let jobs = frame_jobs(dir, max_per_sequence)?;
    let mut out = Vec::with_capacity(jobs.len());
    for (k, (s, i)) in jobs.iter().enumerate() {
        // Training samples use the sweeps as measured (every bundled stage was trained so):
        // their times and the poses are not even read.
        let layout = SequenceLayout::new(s);
        out.push(
            CalibFrame::from_sequence_as_measured(&layout, *i)?
                .with_sequence_guidance(&layout, *i, guided)?,
        );
        progress(k + 1, jobs.len());
    }
    Ok(out)
}

/// The (sequence folder, frame) pairs a loader reads from `dir` (a dataset or one sequence):
/// at most `max_per_sequence` frames of each sequence, evenly spaced.
pub fn frame_jobs(
    dir: &Path,
    max_per_sequence: Option<u32>,
) -> Result<Vec<(PathBuf, u32)>, crate::NetError> {
    let seqs = unicalib_sim::dataset::sequence_folders(dir)
        .map_err(|e| crate::NetError::Data(format!("{}: {e:#}", dir.display())))?;
    let mut jobs = vec![];
    for s in &seqs {
        let n = SequenceLayout::new(s).frame_count()?;
        let take = max_per_sequence.unwrap_or(n).clamp(1, n);
        jobs.extend((0..take).map(|j| (s.clone(), (j as u64 * n as u64 / take as u64) as u32)));
    }
    Ok(jobs)
}

/// A batch as tensors.
#[derive(Debug)]
pub struct Batch {
    pub input: NetInput,
    pub flow: Tensor,
    pub valid: Tensor,
}

/// Stacks samples of one size into tensors on `device`.
pub fn collate(samples: &[Sample], device: tch::Device) -> Batch {
    let (b, h, w) = (
        samples.len() as i64,
        samples[0].height as i64,
        samples[0].width as i64,
    );
    let stack = |f: &dyn Fn(&Sample) -> &[f32], c: i64| {
        let v: Vec<f32> = samples.iter().flat_map(|s| f(s).iter().copied()).collect();
        Tensor::from_slice(&v).view([b, c, h, w]).to_device(device)
    };
    let flow: Vec<f32> = samples
        .iter()
        .flat_map(|s| {
            let (u, v): (Vec<f32>, Vec<f32>) = s.flow.iter().map(|f| (f[0], f[1])).unzip();
            u.into_iter().chain(v)
        })
        .collect();
    Batch {
        input: NetInput {
            lidar_dense: stack(&|s| &s.lidar_dense, 1),
            lidar_sparse: stack(&|s| &s.lidar_sparse, 1),
            camera: stack(&|s| &s.camera_depth, 1),
        },
        flow: Tensor::from_slice(&flow)
            .view([b, 2, h, w])
            .to_device(device),
        valid: stack(&|s| &s.valid, 1),
    }
}
