//! Python tools the tests drive, each pinned and installed on first use into its own virtual
//! environment under `~/.cache/mapmae/`, outside the repository, so a fresh machine needs only
//! python3 (with venv and pip) and the package index.

use std::path::PathBuf;
use std::process::Command;

/// Runs `cmd` to completion and returns its stdout and stderr, failing the test with both if
/// it cannot start or exits unsuccessfully.
pub fn run(cmd: &mut Command, what: &str) -> String {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {what}: {e} (python3 with venv and pip is needed)"));
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{what} failed:\n{text}");
    text
}

/// A pinned PyPI package and the executable it installs.
pub struct Tool {
    pub package: &'static str,
    pub version: &'static str,
    pub executable: &'static str,
    /// An environment variable that, when set, names the venv to use instead.
    pub venv_override: &'static str,
}

impl Tool {
    pub fn venv_dir(&self) -> PathBuf {
        if let Some(dir) = std::env::var_os(self.venv_override) {
            return PathBuf::from(dir);
        }
        let home = std::env::var_os("HOME").map_or_else(std::env::temp_dir, PathBuf::from);
        home.join(".cache/mapmae")
            .join(format!("{}-{}-venv", self.package, self.version))
    }

    /// The executable, installed first unless its `--version` already names the pin (a venv
    /// left by another release is upgraded or downgraded in place).
    pub fn install(&self) -> PathBuf {
        let venv = self.venv_dir();
        let bin = venv.join("bin").join(self.executable);
        let installed = Command::new(&bin)
            .arg("--version")
            .output()
            .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).contains(self.version));
        if !installed {
            run(
                Command::new("python3").args(["-m", "venv"]).arg(&venv),
                "python3 -m venv",
            );
            run(
                Command::new(venv.join("bin/pip"))
                    .args(["install", "--quiet", "--disable-pip-version-check"])
                    .arg(format!("{}=={}", self.package, self.version)),
                &format!("pip install {}", self.package),
            );
        }
        bin
    }
}
