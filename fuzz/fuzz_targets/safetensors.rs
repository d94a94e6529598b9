//! The safetensors container check every checkpoint and weights file passes before libtorch
//! reads it.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let p = unicalib_fuzz::as_file("weights.safetensors", data);
    let _ = unicalib_core::io::safetensors::check_layout(&p);
});
