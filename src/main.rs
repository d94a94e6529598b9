//! The `unicalib` command line: flags are parsed once ([`args`]) and each command runs from
//! its own module ([`cmd`]). See `unicalib --help`.
use anyhow::{Context, Result};
use clap::Parser;

mod args;
mod cmd;
mod progress;

// mimalloc keeps freed pages for reuse: image-sized scratch buffers (completion, rendering)
// then cost no fresh page faults on every call, as they do with glibc's mmap threshold.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    if let Err(e) = run() {
        eprintln!("error: {e}");
        for cause in e.chain().skip(1) {
            eprintln!("  caused by: {cause}");
        }
        std::process::exit(1);
    }
}

fn run() -> Result<()> {
    let cli = args::Cli::parse();
    if let Some(n) = cli.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("setting up the thread pool")?;
    }
    use args::Command as C;
    match &cli.command {
        C::Render(a) => cmd::render::run_render(a),
        C::Overlay(a) => cmd::render::run_overlay(a),
        C::Export(a) => cmd::render::run_export(a),
        C::Demo(a) => cmd::render::run_demo(a),
        C::Bench(c) => cmd::bench::run(c),
        C::Dataset(c) => cmd::dataset::run(c),
        C::Scene(c) => cmd::scene::run(c),
        C::Calibrate(a) => cmd::calibrate::run(a),
        C::Eval(a) => cmd::eval::run(a),
        C::Selftest(a) => cmd::selftest::run(a),
        C::Train(a) => cmd::train::run(a),
        C::Doctor => cmd::doctor::run(),
    }
}
