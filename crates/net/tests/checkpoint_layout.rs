//! A safetensors file whose header lies (a length past the file, a tensor whose shape needs
//! more bytes than its range, a range outside the file, an unknown dtype) is refused before
//! libtorch reads it, naming the file and the tensor.
use unicalib_net::checkpoint::check_layout;

fn file(header: &str, data: usize) -> Vec<u8> {
    let mut f = (header.len() as u64).to_le_bytes().to_vec();
    f.extend(header.as_bytes());
    f.extend(vec![0u8; data]);
    f
}

#[test]
fn lying_safetensors_headers_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let check = |bytes: Vec<u8>| {
        let p = dir.path().join("w.safetensors");
        std::fs::write(&p, bytes).unwrap();
        check_layout(&p).err().map(|e| e.to_string())
    };
    let good = r#"{"a":{"dtype":"F32","shape":[2,3],"data_offsets":[0,24]}}"#;
    assert_eq!(check(file(good, 24)), None);
    // The bundled weights pass.
    let w = unicalib_core::bundled::locate("weights/unicalib-cpu.safetensors").unwrap();
    check_layout(&w).unwrap();
    let cases = [
        (file(good, 20), "outside the file"),
        (
            file(
                r#"{"a":{"dtype":"F32","shape":[2,4],"data_offsets":[0,24]}}"#,
                24,
            ),
            "needs 32 bytes",
        ),
        (
            file(
                r#"{"a":{"dtype":"F32","shape":[4294967296,4294967296,4294967296],"data_offsets":[0,24]}}"#,
                24,
            ),
            "overflows",
        ),
        (
            file(
                r#"{"a":{"dtype":"Q7","shape":[2],"data_offsets":[0,2]}}"#,
                2,
            ),
            "unknown dtype",
        ),
        (
            file(r#"{"a":{"dtype":"F32","data_offsets":[0,4]}}"#, 4),
            "no shape",
        ),
        (file(r#"[1, 2]"#, 0), "not a JSON object"),
        (
            vec![0xff; 8]
                .into_iter()
                .chain(b"{}".iter().copied())
                .collect(),
            "the header claims",
        ),
        (vec![1, 2, 3], "too short"),
    ];
    for (bytes, want) in cases {
        let e = check(bytes).unwrap_or_default();
        assert!(
            e.contains(want) && e.contains("w.safetensors"),
            "{want}: {e}"
        );
    }
}
