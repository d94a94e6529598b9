//! `doctor`: libtorch loads and runs, and whether this build has CUDA.
use anyhow::{Context, Result};

pub fn run() -> Result<()> {
    let v = unicalib_net::libtorch_check().context("running a tensor op through libtorch")?;
    println!(
        "libtorch OK (matmul check = {v}), {} threads",
        rayon::current_num_threads()
    );
    match unicalib_net::libtorch_has_cuda_library() {
        false => println!(
            "CUDA: not in this build (CPU-only libtorch; `make build-cuda` builds one with it)"
        ),
        true => println!(
            "CUDA: in this build; {} device(s) visible, cuDNN {}",
            tch::Cuda::device_count(),
            match tch::Cuda::cudnn_is_available() {
                true => "available",
                false => "not available",
            }
        ),
    }
    Ok(())
}
