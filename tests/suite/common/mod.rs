//! Shared by the integration tests that run the `stride` binary.

use std::process::Command;

/// Runs the binary with `args`: (exit code, stdout, stderr).
pub fn stride(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_stride"))
        .args(args)
        .output()
        .expect("run stride");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}
pub mod dense;
