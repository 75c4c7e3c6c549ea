//! What the tests that run third-party programs share: the target directory, a Python venv
//! under it filled from PyPI on first use (failing with what to install when it cannot), and
//! child processes with their logs.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

/// The target directory this test binary runs from (`<target>/<profile>/deps/<test>`), and the
/// profile directory's name (`release`, `debug`).
pub fn target_and_profile() -> (PathBuf, String) {
    let exe = std::env::current_exe().unwrap_or_else(|e| panic!("current_exe: {e}"));
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .unwrap_or_else(|| panic!("{} is not in <target>/<profile>/deps", exe.display()));
    let target = profile_dir
        .parent()
        .unwrap_or_else(|| panic!("no target dir above {}", profile_dir.display()));
    let profile = profile_dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    (target.to_path_buf(), profile)
}

/// A command's exit code, stdout and stderr, for a failure message.
pub fn output_text(out: &Output) -> String {
    format!(
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// A Python venv `<target>/<name>` holding `package==version` from PyPI, made on first use;
/// `import_name` is the module that must import. The venv's python, or what failed (and what
/// to install).
pub fn venv_with(
    name: &str,
    package: &str,
    version: &str,
    import_name: &str,
    needed_by: &str,
) -> Result<PathBuf, String> {
    let (target, _) = target_and_profile();
    let venv = target.join(name);
    let py = venv.join("bin/python");
    let check = format!(
        "import importlib.metadata as m; import {import_name}; print(m.version('{package}'))"
    );
    let has_it = |py: &Path| {
        Command::new(py)
            .args(["-c", &check])
            .output()
            .is_ok_and(|o| {
                o.status.success() && String::from_utf8_lossy(&o.stdout).trim() == version
            })
    };
    if has_it(&py) {
        return Ok(py);
    }
    let made = Command::new("python3")
        .args(["-m", "venv"])
        .arg(&venv)
        .output()
        .map_err(|e| format!("cannot run python3 to make a venv for {package} (install python3 and its venv module): {e}"))?;
    if !made.status.success() {
        return Err(format!(
            "python3 -m venv {} failed (install python3-venv):\n{}",
            venv.display(),
            output_text(&made)
        ));
    }
    let pip = Command::new(&py)
        .args(["-m", "pip", "install", "--disable-pip-version-check", "-q"])
        .arg(format!("{package}=={version}"))
        .output()
        .map_err(|e| format!("cannot run {}: {e}", py.display()))?;
    if !pip.status.success() || !has_it(&py) {
        return Err(format!(
            "cannot install {package}=={version} from PyPI into {}: {needed_by} need it (pip install {package}=={version}).\n{}",
            venv.display(),
            output_text(&pip)
        ));
    }
    Ok(py)
}

/// The `pkg==X` pin of a requirements file.
pub fn pin(requirements: &Path, package: &str) -> String {
    let text = std::fs::read_to_string(requirements)
        .unwrap_or_else(|e| panic!("{}: {e}", requirements.display()));
    text.lines()
        .find_map(|l| l.trim().strip_prefix(&format!("{package}==")))
        .map(|v| v.trim().to_string())
        .unwrap_or_else(|| panic!("{}: no `{package}==X` line", requirements.display()))
}

/// Starts `c` with its stdout and stderr in `dir/<what>.out` and `.err`.
pub fn spawn(mut c: Command, what: &str, dir: &Path) -> Child {
    let stem = what.replace(' ', "-");
    let log = |suffix: &str| {
        std::fs::File::create(dir.join(format!("{stem}.{suffix}")))
            .unwrap_or_else(|e| panic!("{e}"))
    };
    c.stdout(log("out"))
        .stderr(log("err"))
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start the {what}: {e}"))
}

/// Waits for `child` to exit; kills it and panics after `timeout`.
pub fn wait_for(child: &mut Child, what: &str, timeout: Duration) -> Option<i32> {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if let Ok(Some(status)) = child.try_wait() {
            return status.code();
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    let _ = child.wait();
    panic!("the {what} did not finish within {timeout:?}");
}

/// Sends `signal` to `child`, waits up to `timeout` for it to exit, then kills it; reaped.
pub fn signal_and_reap(child: &mut Child, signal: i32, timeout: Duration) {
    // SAFETY: kill(2) on our own child's pid with a valid signal number.
    unsafe {
        libc::kill(child.id() as libc::pid_t, signal);
    }
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
}
