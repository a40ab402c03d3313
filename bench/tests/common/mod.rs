//! What the process-level tests share.

use std::path::{Path, PathBuf};

/// A binary of the workspace, next to `bench` in the target folder.
pub fn bin(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_BIN_EXE_bench")).with_file_name(name);
    assert!(
        p.exists(),
        "{} is missing: build the whole workspace (cargo test --workspace)",
        p.display()
    );
    p
}
