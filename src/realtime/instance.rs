//! Single-instance guards: one daemon per CAN interface and one per telemetry service on a
//! machine.
//!
//! Two daemons on one bus are two masters that both drive the amplifier; two on one telemetry
//! service leave the second without telemetry. Each guard is an exclusive `flock(2)` on a lock
//! file named after the interface or the service, held for the daemon's lifetime (the kernel
//! drops it when the process ends, however it ends, so a stale file never blocks a restart).
//! The holder writes its pid into the file, so a refusal names the other instance.
//!
//! The folder is `$LATHE_AVC_LOCK_DIR` when set, else the first of `/run/lathe-avc` (root, or a
//! systemd `RuntimeDirectory`), `$XDG_RUNTIME_DIR/lathe-avc` and `/tmp/lathe-avc` in which a
//! lock file can be opened. A daemon on another machine (or with another lock folder) is not
//! seen here; on the bus the SocketCAN backend catches it as another master.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// Environment variable naming the folder of the lock files (overrides the default search).
pub const LOCK_DIR_ENV: &str = "LATHE_AVC_LOCK_DIR";

/// A held guard; dropping it (or the process ending) releases it.
#[derive(Debug)]
pub struct InstanceLock {
    _file: File,
    path: PathBuf,
}

impl InstanceLock {
    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// The folders tried for the lock files, in order.
pub fn lock_dirs() -> Vec<PathBuf> {
    if let Some(dir) = std::env::var_os(LOCK_DIR_ENV).filter(|d| !d.is_empty()) {
        return vec![PathBuf::from(dir)];
    }
    let mut dirs = vec![PathBuf::from("/run/lathe-avc")];
    if let Some(runtime) = std::env::var_os("XDG_RUNTIME_DIR").filter(|d| !d.is_empty()) {
        dirs.push(PathBuf::from(runtime).join("lathe-avc"));
    }
    dirs.push(PathBuf::from("/tmp/lathe-avc"));
    dirs
}

/// The lock file's name for `kind` ("can", "telemetry") and `name` (the interface or service):
/// every character outside `[A-Za-z0-9._-]` becomes `_`.
pub fn lock_file_name(kind: &str, name: &str) -> String {
    let clean: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("{kind}-{clean}.lock")
}

/// Takes the guard for `what` (for messages, e.g. `CAN interface "can0"`), in the lock file
/// `kind`-`name`. The error says which other instance (pid) holds it, and where.
pub fn acquire(kind: &str, name: &str, what: &str) -> Result<InstanceLock, String> {
    let file_name = lock_file_name(kind, name);
    let mut tried = Vec::new();
    for dir in lock_dirs() {
        let path = dir.join(&file_name);
        let file = match open_lock_file(&dir, &path) {
            Ok(file) => file,
            Err(e) => {
                tried.push(format!("{}: {e}", path.display()));
                continue;
            }
        };
        return lock(file, path, what);
    }
    Err(format!(
        "no lock file for the single-instance guard of {what} could be opened ({}); set {LOCK_DIR_ENV} to a writable folder",
        tried.join("; ")
    ))
}

fn open_lock_file(dir: &Path, path: &Path) -> std::io::Result<File> {
    if !dir.is_dir() {
        std::fs::create_dir_all(dir)?;
        // Shared like /tmp (sticky, world-writable), so that another user's daemon finds the
        // same locks; failing that (not ours), the folder is usable as it is.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o1777));
        }
    }
    match OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
    {
        Ok(file) => Ok(file),
        // Another user's file: a read-only descriptor takes the lock all the same.
        Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied && path.exists() => {
            File::open(path)
        }
        Err(e) => Err(e),
    }
}

fn lock(mut file: File, path: PathBuf, what: &str) -> Result<InstanceLock, String> {
    match file.try_lock() {
        Ok(()) => {
            // Best effort: a read-only descriptor (another user's file) cannot take the pid.
            let _ = file
                .set_len(0)
                .and_then(|()| file.rewind())
                .and_then(|()| writeln!(file, "{}", std::process::id()));
            Ok(InstanceLock { _file: file, path })
        }
        Err(TryLockError::WouldBlock) => {
            let mut text = String::new();
            let _ = file.read_to_string(&mut text);
            let holder = match text.trim().parse::<u32>() {
                Ok(pid) => format!("pid {pid}"),
                Err(_) => "pid unknown".to_owned(),
            };
            Err(format!(
                "another lathe-avc daemon ({holder}) already runs on {what} (lock {}): stop it first",
                path.display()
            ))
        }
        Err(TryLockError::Error(e)) => Err(format!("locking {}: {e}", path.display())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_file_names() {
        assert_eq!(lock_file_name("can", "can0"), "can-can0.lock");
        assert_eq!(
            lock_file_name("telemetry", "lathe-avc/telemetry"),
            "telemetry-lathe-avc_telemetry.lock"
        );
    }

    #[test]
    fn a_second_guard_is_refused_with_the_holders_pid() {
        let dir = std::env::temp_dir().join(format!("lathe-avc-lock-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("can-vcan9.lock");
        let first = lock(
            open_lock_file(&dir, &path).expect("open"),
            path.clone(),
            "x",
        )
        .expect("first guard");
        let second = open_lock_file(&dir, &path).expect("open again");
        let e = lock(second, path.clone(), "CAN interface \"vcan9\"").expect_err("held");
        assert!(
            e.contains(&format!("pid {}", std::process::id()))
                && e.contains("CAN interface \"vcan9\""),
            "{e}"
        );
        drop(first);
        let third = open_lock_file(&dir, &path).expect("open");
        assert!(lock(third, path, "x").is_ok(), "released with the first");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
