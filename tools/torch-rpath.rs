//! The build script of the crates that link libtorch (the binary and `unicalib-net`, whose
//! tests are binaries too): points the rpath at the real torch/lib folder of the wheel
//! installed by `tools/setup-libtorch.sh`, so they run without LD_LIBRARY_PATH. The real folder (not
//! `.deps/libtorch/lib`, which holds symlinks) matters: libtorch_cpu.so finds libcudart and
//! libcupti through its own `$ORIGIN/../../nvidia/...` rpath.
use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    // `.cargo/config.toml` sets LIBTORCH to the workspace's `.deps/libtorch` (absolute), whose
    // wheel sits beside it.
    let real_lib = std::env::var("LIBTORCH")
        .map(|lt| PathBuf::from(lt).join("../torch-wheel/torch/lib"))
        .ok()
        .and_then(|p| std::fs::canonicalize(p).ok());
    let lib = if let Some(real_lib) = real_lib {
        real_lib
    } else if let Ok(lt) = std::env::var("LIBTORCH") {
        // A user-provided libtorch (e.g. a CUDA build from pytorch.org).
        let p = PathBuf::from(lt).join("lib");
        std::fs::canonicalize(&p).unwrap_or(p)
    } else {
        println!("cargo:warning=libtorch not found: run tools/setup-libtorch.sh (make does it)");
        return;
    };
    println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    // tch's symbols must be kept even where only the C++ side references them.
    println!("cargo:rustc-link-arg=-Wl,--no-as-needed");
    // A CUDA libtorch (`make build-cuda`): nothing calls into libtorch_cuda.so directly (its
    // kernels register themselves when it loads), so the linker's --as-needed, in force where
    // torch-sys names it, drops it; name it again here, after --no-as-needed.
    let cuda = std::env::var("LIBTORCH")
        .map(|lt| PathBuf::from(lt).join("lib/libtorch_cuda.so").exists())
        .unwrap_or(false);
    if cuda {
        println!("cargo:rustc-link-arg=-ltorch_cuda");
        println!("cargo:rustc-link-arg=-lc10_cuda");
    }
}
