//! What the command-line tests check of every run: it succeeded, or its stderr says why.

use std::process::Output;

/// Asserts that the command exited successfully, showing its stderr when it did not.
pub fn succeeded(out: &Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
