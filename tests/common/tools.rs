//! Outside tools the real-client tests drive (Pd, liblo's `oscsend`, a Python with a package,
//! `systemd-analyze`): found, or the test fails under `CI=true` and skips loudly elsewhere.

use std::path::{Path, PathBuf};
use std::process::Command;

/// Whether this run is CI's, where every outside tool must be there (`.ci/run` installs them).
pub fn under_ci() -> bool {
    std::env::var("CI").as_deref() == Ok("true")
}

/// `None` with a loud SKIPPED line outside CI; a failure under CI, naming what to install.
pub fn missing<T>(what: &str, install: &str) -> Option<T> {
    assert!(
        !under_ci(),
        "{what} is missing: CI must provide it ({install}; .ci/run does)"
    );
    eprintln!("SKIPPED: {what} is missing; install it with {install}");
    None
}

/// The program `name` on the PATH, or [`missing`] (with the Debian package to install).
pub fn program(name: &str, package: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|p| is_executable(p))
        .or_else(|| missing(name, &format!("`apt-get install {package}`")))
}

fn is_executable(p: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    p.metadata()
        .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

/// The Python interpreter of `THIRDARM_PYTHON` (CI sets its venv's), else `python3`, if it
/// imports `module`; else [`missing`] (with the pip package to install).
pub fn python_with(module: &str, pip_package: &str) -> Option<String> {
    let python = std::env::var("THIRDARM_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = Command::new(&python)
        .args(["-c", &format!("import {module}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        Some(python)
    } else {
        missing(
            &format!("a Python with `{module}` ({python})"),
            &format!("`pip install {pip_package}` into the venv THIRDARM_PYTHON names"),
        )
    }
}

/// The repository's root (where `examples/`, `deploy/` and `docs/` are).
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Debian's own Python (`/usr/bin/python3`, where `apt-get install python3-X` puts modules) if it
/// imports `module`; else [`missing`] (with the Debian package to install).
pub fn debian_python_with(module: &str, package: &str) -> Option<String> {
    let python = "/usr/bin/python3";
    let ok = Command::new(python)
        .args(["-c", &format!("import {module}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        Some(python.into())
    } else {
        missing(
            &format!("{python} with `{module}`"),
            &format!("`apt-get install {package}`"),
        )
    }
}
