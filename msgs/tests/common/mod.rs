//! Shared helpers of the integration tests that run real ROS 2 Python peers
//! from the project's venv.

#![allow(dead_code)] // each test binary uses a different subset

use std::path::{Path, PathBuf};
use std::process::Command;

/// The repository root (this crate is `msgs/` inside it).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("msgs/ has a parent directory")
        .to_path_buf()
}

/// The venv's Python. Panics with what to do when the venv is missing:
/// these tests must fail, never pass silently, without real rclpy.
pub fn venv_python() -> PathBuf {
    let python = repo_root().join(".venv").join("bin").join("python");
    assert!(
        python.exists(),
        "the Python venv with real rclpy is missing ({} not found).\n\
         Create it with:  scripts/setup_python.sh   (from the repository root)",
        python.display()
    );
    python
}

/// A Python script committed under `msgs/tests/py/`.
pub fn py_script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("py")
        .join(name)
}

/// `python SCRIPT ARGS...` from the venv, with `scripts/ros_env.sh` sourced,
/// under `timeout -k 5 TIMEOUT_S` so a hung peer cannot hang the test.
pub fn python_command(timeout_s: u32, script: &Path, args: &[&str]) -> Command {
    let python = venv_python();
    let ros_env = repo_root().join("scripts").join("ros_env.sh");
    let mut cmd = Command::new("bash");
    cmd.arg("-c")
        .arg(r#"source "$1" && shift && exec timeout -k 5 "$@""#)
        .arg("bash")
        .arg(ros_env)
        .arg(timeout_s.to_string())
        .arg(python)
        .arg(script)
        .args(args)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .env("PYTHONUNBUFFERED", "1");
    cmd
}
