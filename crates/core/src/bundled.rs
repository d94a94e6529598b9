//! The files that ship with the repository (the default scene, the network weights), found
//! from wherever the binary runs.
//!
//! The README's commands run in the repository root, where `weights/...` is a plain relative
//! path. Someone calibrating their own KITTI folder runs the binary from that folder instead,
//! and the bundled defaults must still be found there: a bundled file is looked for, in order,
//! in the working directory, in `$UNICALIB_HOME`, in the repository the running binary was
//! built in (cargo puts it at `<repo>/target/<profile>/unicalib`) and in the source tree this
//! crate was compiled from. Only defaults are looked up this way; a path the user gives means
//! exactly that path.
use std::path::{Path, PathBuf};

/// The environment variable that names a unicalib checkout (or a copy of its `scenes/` and
/// `weights/`) to take bundled files from.
pub const HOME_VAR: &str = "UNICALIB_HOME";

/// The bundled default scene: no training sequence uses it (they use other seeds).
pub const SCENE: &str = "scenes/urban.gltf";

/// How many folders above the running binary may hold the repository: `target/release/unicalib`
/// is two below it, a test binary in `target/release/deps/` three.
const EXE_LEVELS: usize = 4;

/// A bundled file that is in none of the places [`locate`] looks.
#[derive(Debug, thiserror::Error)]
#[error(
    "bundled file {file} not found in {} (run from the unicalib repository, or set {HOME_VAR} to it)",
    list(searched)
)]
pub struct NotFound {
    pub file: PathBuf,
    pub searched: Vec<PathBuf>,
}

fn list(paths: &[PathBuf]) -> String {
    let v: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
    v.join(", ")
}

/// The folders a bundled file may lie under, in the order they are tried (duplicates removed).
/// The working directory comes first and as `.`, so that paths found there print as short
/// relative ones, as before this lookup existed.
pub fn roots() -> Vec<PathBuf> {
    let mut out = vec![PathBuf::from(".")];
    if let Some(home) = std::env::var_os(HOME_VAR).filter(|h| !h.is_empty()) {
        out.push(PathBuf::from(home));
    }
    if let Ok(exe) = std::env::current_exe() {
        out.extend(
            exe.ancestors()
                .skip(1)
                .take(EXE_LEVELS)
                .map(Path::to_path_buf),
        );
    }
    out.push(source_root());
    let mut seen: Vec<PathBuf> = Vec::new();
    out.retain(|r| {
        let key = r.canonicalize().unwrap_or_else(|_| r.clone());
        let new = !seen.contains(&key);
        seen.push(key);
        new
    });
    out
}

/// The workspace this crate was compiled in (two folders above `crates/core`).
fn source_root() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    root.canonicalize().unwrap_or(root)
}

/// The first of [`roots`] that holds `rel` (a repository-relative path such as
/// `weights/unicalib-cpu.safetensors`), joined to it.
pub fn locate(rel: &str) -> Result<PathBuf, NotFound> {
    locate_in(rel, &roots())
}

fn locate_in(rel: &str, roots: &[PathBuf]) -> Result<PathBuf, NotFound> {
    let rel = Path::new(rel);
    for root in roots {
        let p = if root == Path::new(".") {
            rel.to_path_buf()
        } else {
            root.join(rel)
        };
        if p.is_file() {
            return Ok(p);
        }
    }
    Err(NotFound {
        file: rel.to_path_buf(),
        searched: roots.to_vec(),
    })
}

/// The bundled scene, [`SCENE`].
pub fn scene() -> Result<PathBuf, NotFound> {
    locate(SCENE)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_root_that_holds_the_file_wins_and_a_miss_names_every_root() {
        let a = tempfile::tempdir().unwrap();
        let b = tempfile::tempdir().unwrap();
        std::fs::create_dir(b.path().join("weights")).unwrap();
        std::fs::write(b.path().join("weights/w.safetensors"), b"x").unwrap();
        let roots = vec![a.path().to_path_buf(), b.path().to_path_buf()];
        assert_eq!(
            locate_in("weights/w.safetensors", &roots).unwrap(),
            b.path().join("weights/w.safetensors")
        );
        // A folder of that name is not the file.
        std::fs::create_dir_all(a.path().join("weights/w.safetensors")).unwrap();
        assert_eq!(
            locate_in("weights/w.safetensors", &roots).unwrap(),
            b.path().join("weights/w.safetensors")
        );
        let e = locate_in("weights/none.safetensors", &roots).unwrap_err();
        assert_eq!(e.searched, roots);
        let msg = e.to_string();
        assert!(
            msg.contains("weights/none.safetensors")
                && msg.contains(&a.path().display().to_string())
                && msg.contains(&b.path().display().to_string())
                && msg.contains(HOME_VAR),
            "{msg}"
        );
    }

    #[test]
    fn the_bundled_files_are_found_from_the_test_binary() {
        // Unit tests run in crates/core, which has no scenes/: the scene is found above it.
        assert_eq!(scene().unwrap(), source_root().join(SCENE));
        let r = roots();
        assert_eq!(r[0], PathBuf::from("."));
        let canon: Vec<PathBuf> = r.iter().filter_map(|p| p.canonicalize().ok()).collect();
        assert!(canon.contains(&source_root()), "{r:?}");
        assert_eq!(canon.len(), r.len(), "duplicates kept: {r:?}");
        let mut dedup = canon.clone();
        dedup.sort();
        dedup.dedup();
        assert_eq!(dedup.len(), canon.len(), "duplicates kept: {r:?}");
    }
}
