//! The real motion capture beside the repository (`../shared/data`). A fresh clone has
//! none, so the tests that need it skip, saying why on stderr.

use std::path::PathBuf;

/// `../shared/data`, or `None` (with the reason on stderr) when it is absent.
pub fn shared_data() -> Option<PathBuf> {
    present(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"),
        "",
    )
}

/// The Bandai clips with their `labels.csv`, or `None` (with the reason on stderr).
pub fn bandai() -> Option<PathBuf> {
    present(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/bandai-2"),
        "labels.csv",
    )
}

/// `dir` when it holds `file` (or, for an empty `file`, exists as a folder).
fn present(dir: PathBuf, file: &str) -> Option<PathBuf> {
    if dir.join(file).exists() && dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "skipped: {} is absent (real data lives outside the repository; a fresh clone has no ../shared)",
            dir.join(file).display()
        );
        None
    }
}
