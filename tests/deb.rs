//! The Debian package for real: `cargo deb` packs the binary under test (`--no-build`: this
//! test's build made it; `cargo deb` alone builds it first) with the metadata of Cargo.toml's
//! `[package.metadata.deb]`; its control fields, conffiles and file list are checked, `lintian`
//! finds no error in it, and it is installed, installed again, and purged in a Debian chroot made
//! by `debootstrap` (cached under target/deb-chroot, a fresh copy each run), where
//! `systemd-analyze verify` passes on the installed units and `lathe-avc check` passes on the
//! installed configuration as the daemon's user. The tools (cargo-deb, lintian, debootstrap) are
//! installed when missing; that needs root, as the chroot does.
//!
//! What `check` needs of the chroot (src/commands/check.rs): no CAN interface (only `run` opens
//! the SocketCAN backend); it loads the configuration, designs the law, screens it and checks
//! that `realtime.cpu` (1 in configs/lathe-can.toml) is a CPU this process may run on, so the
//! machine needs two CPUs, as the lathe's controller does.
//!
//! A slow test, in its own binary so that the `it` suite does not wait for it: about 3 min on
//! its first run (installing cargo-deb, making the chroot), under a minute after (most of it
//! `cargo deb` compressing the binary and its symbols).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Instant;

const PACKAGE: &str = "lathe-avc";
const CONFIG: &str = "/etc/lathe-avc/lathe-avc.toml";
const UNITS: [&str; 2] = ["lathe-avc.service", "lathe-avc-gateway.service"];
const UNIT_DIR: &str = "usr/lib/systemd/system";

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The cargo target directory: the binary under test is its release/lathe-avc.
fn target_dir() -> PathBuf {
    let bin = Path::new(env!("CARGO_BIN_EXE_lathe-avc"));
    bin.parent()
        .and_then(Path::parent)
        .unwrap_or_else(|| panic!("{} has no target directory", bin.display()))
        .to_path_buf()
}

/// Runs `cmd`; its output, whatever the exit status.
fn output(cmd: &mut Command) -> Output {
    cmd.output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"))
}

/// Runs `cmd`, which must succeed; its stdout.
fn stdout_of(cmd: &mut Command) -> String {
    let out = output(cmd);
    assert!(
        out.status.success(),
        "{cmd:?} failed ({}):\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn runs(program: &str, arg: &str) -> bool {
    Command::new(program)
        .arg(arg)
        .output()
        .is_ok_and(|o| o.status.success())
}

fn is_root() -> bool {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() == 0 }
}

/// Installs the Debian packages `packages` unless `program` runs already.
fn apt_install_for(program: &str, packages: &[&str]) {
    if runs(program, "--version") {
        return;
    }
    assert!(
        is_root(),
        "{program} is missing and this is not root: apt-get install {}",
        packages.join(" ")
    );
    let apt = |args: &[&str]| {
        stdout_of(
            Command::new("apt-get")
                .args(["-o", "DPkg::Lock::Timeout=600"])
                .args(args)
                .env("DEBIAN_FRONTEND", "noninteractive"),
        )
    };
    apt(&["update", "-qq"]);
    apt(&[
        &["install", "-y", "-qq", "--no-install-recommends"],
        packages,
    ]
    .concat());
    assert!(
        runs(program, "--version"),
        "{program} does not run after installing it"
    );
}

fn cargo() -> Command {
    Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()))
}

/// `cargo deb --no-build` into a fresh folder under target/; the package's path.
fn build_package() -> PathBuf {
    // `--no-build` packs target/release/lathe-avc: it must be the binary this test was built with.
    let bin = Path::new(env!("CARGO_BIN_EXE_lathe-avc"));
    assert!(
        bin.ends_with("release/lathe-avc"),
        "{} is not the release binary cargo deb packs: run this test with --release (as .ci/run does)",
        bin.display()
    );
    if !cargo()
        .args(["deb", "--version"])
        .output()
        .is_ok_and(|o| o.status.success())
    {
        stdout_of(cargo().args(["install", "cargo-deb", "--locked"]));
    }
    let out_dir = target_dir().join("deb-test");
    let _ = std::fs::remove_dir_all(&out_dir);
    std::fs::create_dir_all(&out_dir).unwrap_or_else(|e| panic!("{}: {e}", out_dir.display()));
    stdout_of(
        cargo()
            .args(["deb", "--no-build", "--output"])
            .arg(&out_dir)
            .current_dir(repo()),
    );
    let debs: Vec<PathBuf> = std::fs::read_dir(&out_dir)
        .unwrap_or_else(|e| panic!("{e}"))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "deb"))
        .collect();
    match debs.as_slice() {
        [deb] => deb.clone(),
        _ => panic!("cargo deb made {debs:?} in {}", out_dir.display()),
    }
}

/// The control fields (`dpkg-deb --field`), the conffiles and the maintainer scripts; the
/// packages Depends names (the first of each set of alternatives).
fn check_control(deb: &Path) -> Vec<String> {
    eprintln!(
        "{}",
        stdout_of(Command::new("dpkg-deb").arg("--info").arg(deb))
    );
    let fields = stdout_of(Command::new("dpkg-deb").arg("--field").arg(deb));
    let field = |name: &str| {
        fields
            .lines()
            .find_map(|l| l.strip_prefix(&format!("{name}: ")))
            .unwrap_or_else(|| panic!("no {name} field in:\n{fields}"))
            .to_string()
    };
    let arch = stdout_of(Command::new("dpkg").arg("--print-architecture"));
    assert_eq!(field("Package"), PACKAGE);
    assert_eq!(field("Version"), format!("{}-1", env!("CARGO_PKG_VERSION")));
    assert_eq!(field("Architecture"), arch.trim());
    assert_eq!(field("Section"), "misc");
    assert_eq!(field("Priority"), "optional");
    assert!(field("Maintainer").contains('@'), "{fields}");
    // cargo-deb wraps a synopsis over 79 characters into the long description.
    assert!(
        env!("CARGO_PKG_DESCRIPTION").len() <= 79,
        "Cargo.toml's description is too long for a Debian synopsis (at most 79 characters)"
    );
    assert!(
        field("Description").starts_with(env!("CARGO_PKG_DESCRIPTION")),
        "{fields}"
    );
    let depends = field("Depends");
    for needed in ["libc6", "passwd", "procps"] {
        assert!(
            depends.contains(needed),
            "Depends: {depends} lacks {needed}"
        );
    }
    let ctrl = |file: &str| stdout_of(Command::new("dpkg-deb").arg("--info").arg(deb).arg(file));
    assert_eq!(ctrl("conffiles").trim(), CONFIG, "the conffiles");
    let postinst = ctrl("postinst");
    for script in ["postinst", "prerm", "postrm"] {
        assert!(ctrl(script).starts_with("#!/bin/sh"), "{script}");
    }
    // The only call to systemd: reload the unit files.
    let commands: Vec<&str> = postinst
        .lines()
        .map(str::trim)
        .filter(|l| !l.starts_with('#'))
        .filter(|l| {
            ["systemctl", "deb-systemd", "invoke-rc.d", "service "]
                .iter()
                .any(|c| l.contains(c))
        })
        .collect();
    assert!(
        commands
            .iter()
            .all(|l| l.starts_with("systemctl --system daemon-reload")),
        "postinst must enable and start nothing: {commands:?}"
    );
    depends
        .split(',')
        .filter_map(|d| d.split(['|', '(']).next())
        .map(|d| d.trim().to_string())
        .filter(|d| !d.is_empty())
        .collect()
}

/// The file list (`dpkg-deb --contents`): exactly the binary, the units, the configuration,
/// one man page per generated page, the completions and the documentation (the README and the
/// guide's pages and figures beside it, where its links point).
fn check_contents(deb: &Path) -> Vec<String> {
    let listing = stdout_of(Command::new("dpkg-deb").arg("--contents").arg(deb));
    let mut files = Vec::new();
    for line in listing.lines() {
        let fields: Vec<&str> = line.split_whitespace().collect();
        let (Some(mode), Some(path)) = (fields.first(), fields.get(5)) else {
            panic!("unexpected dpkg-deb --contents line: {line}");
        };
        assert!(
            matches!(fields.get(1), Some(&"root/root" | &"0/0")),
            "not owned by root: {line}"
        );
        if mode.starts_with('-') {
            let expected_mode = if *path == "./usr/bin/lathe-avc" {
                "-rwxr-xr-x"
            } else {
                "-rw-r--r--"
            };
            assert_eq!(*mode, expected_mode, "{line}");
            files.push(path.trim_start_matches("./").to_string());
        }
    }
    let mut expected: BTreeSet<String> = [
        "usr/bin/lathe-avc",
        "etc/lathe-avc/lathe-avc.toml",
        "usr/share/bash-completion/completions/lathe-avc",
        "usr/share/zsh/vendor-completions/_lathe-avc",
        "usr/share/fish/vendor_completions.d/lathe-avc.fish",
        "usr/share/doc/lathe-avc/README.md",
        "usr/share/doc/lathe-avc/copyright",
        "usr/share/doc/lathe-avc/changelog.Debian.gz",
        "usr/share/lintian/overrides/lathe-avc",
    ]
    .into_iter()
    .map(String::from)
    .collect();
    expected.extend(UNITS.iter().map(|u| format!("{UNIT_DIR}/{u}")));
    let pages =
        std::fs::read_dir(repo().join("docs/man")).unwrap_or_else(|e| panic!("docs/man: {e}"));
    for page in pages {
        let name = page.unwrap_or_else(|e| panic!("{e}")).file_name();
        expected.insert(format!("usr/share/man/man1/{}.gz", name.to_string_lossy()));
    }
    for folder in ["docs/src", "docs/src/reference", "docs/src/figures"] {
        let entries = std::fs::read_dir(repo().join(folder))
            .unwrap_or_else(|e| panic!("{folder}: {e}"))
            .map(|e| e.unwrap_or_else(|e| panic!("{e}")).path());
        for path in entries.filter(|p| p.is_file()) {
            let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
            let keep = folder.ends_with("figures") || path.extension().is_some_and(|e| e == "md");
            if let (Some(name), true) = (name, keep) {
                expected.insert(format!("usr/share/doc/lathe-avc/{folder}/{name}"));
            }
        }
    }
    let got: BTreeSet<String> = files.iter().cloned().collect();
    assert_eq!(
        got, expected,
        "the package's files (left: in it; right: expected)\n{listing}"
    );
    files
}

/// `lintian` on the package: its report is printed; no error (E:) may be in it.
fn check_lintian(deb: &Path) {
    apt_install_for("lintian", &["lintian"]);
    let out = output(Command::new("lintian").arg(deb));
    let report = String::from_utf8_lossy(&out.stdout);
    eprintln!(
        "lintian ({}):\n{report}{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert_ne!(out.status.code(), Some(2), "lintian itself failed");
    let errors: Vec<&str> = report.lines().filter(|l| l.starts_with("E: ")).collect();
    assert!(errors.is_empty(), "lintian errors:\n{}", errors.join("\n"));
}

/// The mount points at or under `dir`, deepest first.
fn mounts_under(dir: &Path) -> Vec<PathBuf> {
    let info = std::fs::read_to_string("/proc/self/mountinfo").unwrap_or_default();
    let mut points: Vec<PathBuf> = info
        .lines()
        .filter_map(|l| l.split(' ').nth(4))
        .map(PathBuf::from)
        .filter(|p| p.starts_with(dir))
        .collect();
    points.sort_by_key(|p| std::cmp::Reverse(p.as_os_str().len()));
    points
}

/// Removes `dir` after unmounting what an interrupted run left mounted under it (never through
/// a mount: `rm --one-file-system`).
fn remove_tree(dir: &Path) {
    for point in mounts_under(dir) {
        stdout_of(Command::new("umount").arg("--lazy").arg(&point));
    }
    if dir.exists() {
        stdout_of(
            Command::new("rm")
                .args(["-rf", "--one-file-system"])
                .arg(dir),
        );
    }
}

/// The host's Debian suite and mirror (the chroot matches the host).
fn suite_and_mirror() -> (String, String) {
    let release = std::fs::read_to_string("/etc/os-release").unwrap_or_default();
    let suite = release
        .lines()
        .find_map(|l| l.strip_prefix("VERSION_CODENAME="))
        .map(|s| s.trim_matches('"').to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| panic!("/etc/os-release names no VERSION_CODENAME:\n{release}"));
    let sources = std::fs::read_to_string("/etc/apt/sources.list.d/debian.sources")
        .or_else(|_| std::fs::read_to_string("/etc/apt/sources.list"))
        .unwrap_or_default();
    let mirror = sources
        .lines()
        .filter(|l| l.starts_with("URIs:") || l.starts_with("deb "))
        .flat_map(str::split_whitespace)
        .find(|word| word.starts_with("http") && !word.contains("security"))
        .unwrap_or("http://deb.debian.org/debian")
        .to_string();
    (suite, mirror)
}

/// A minimal Debian root with the package's dependencies `depends` and systemd (for
/// `systemd-analyze`), made once by debootstrap under target/deb-chroot/ in a folder named by
/// its suite and packages (so a change of Depends makes a new one); made in a side folder and
/// renamed, so an interrupted run leaves none.
fn base_root(depends: &[String]) -> PathBuf {
    let (suite, mirror) = suite_and_mirror();
    let mut packages: Vec<&str> = depends.iter().map(String::as_str).collect();
    packages.push("systemd");
    packages.sort_unstable();
    packages.dedup();
    let include = packages.join(",");
    let cache = target_dir().join("deb-chroot");
    let base = cache.join(format!("base-{suite}-{include}"));
    if base.join("usr/bin/systemd-analyze").exists() {
        return base;
    }
    assert!(is_root(), "the chroot needs root");
    apt_install_for("debootstrap", &["debootstrap"]);
    // Older bases (other packages) go.
    if let Ok(entries) = std::fs::read_dir(&cache) {
        for entry in entries.flatten() {
            if entry.file_name().to_string_lossy().starts_with("base") {
                remove_tree(&entry.path());
            }
        }
    }
    let making = cache.join("base.making");
    std::fs::create_dir_all(&cache).unwrap_or_else(|e| panic!("{e}"));
    let started = Instant::now();
    stdout_of(
        Command::new("debootstrap")
            .args(["--variant=minbase", &format!("--include={include}"), &suite])
            .arg(&making)
            .arg(&mirror),
    );
    // debootstrap may leave its own mounts behind on some hosts.
    for point in mounts_under(&making) {
        stdout_of(Command::new("umount").arg("--lazy").arg(&point));
    }
    std::fs::rename(&making, &base).unwrap_or_else(|e| panic!("{e}"));
    eprintln!(
        "deb: debootstrap {suite} with {include} from {mirror}: {:.0} s",
        started.elapsed().as_secs_f64()
    );
    base
}

/// /proc mounted in the chroot, unmounted when dropped (a failing test included).
struct ProcMount(PathBuf);

impl ProcMount {
    fn new(root: &Path) -> Self {
        let point = root.join("proc");
        stdout_of(
            Command::new("mount")
                .args(["-t", "proc", "proc"])
                .arg(&point),
        );
        Self(point)
    }
}

impl Drop for ProcMount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// A command run inside `root` (as root unless `user` is given as uid:gid), with a plain
/// environment.
fn in_root(root: &Path, user: Option<&str>, args: &[&str]) -> Command {
    let mut cmd = Command::new("chroot");
    if let Some(user) = user {
        cmd.arg(format!("--userspec={user}"));
    }
    cmd.arg(root)
        .args(args)
        .env_clear()
        .env("PATH", "/usr/sbin:/usr/bin:/sbin:/bin")
        .env("LANG", "C.UTF-8");
    cmd
}

/// Every path in `root`, relative, but for the kernel's file systems, the scratch folders (/run
/// is a tmpfs on a real system) and
/// dpkg's and apt's own records.
fn paths(root: &Path) -> BTreeSet<PathBuf> {
    const SKIP: [&str; 9] = [
        "proc",
        "sys",
        "dev",
        "run",
        "tmp",
        "var/lib/dpkg",
        "var/lib/apt",
        "var/log",
        "var/cache",
    ];
    fn walk(root: &Path, dir: &Path, out: &mut BTreeSet<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            let Ok(relative) = path.strip_prefix(root) else {
                continue;
            };
            if SKIP.iter().any(|s| relative == Path::new(s)) {
                continue;
            }
            out.insert(relative.to_path_buf());
            if entry.file_type().is_ok_and(|t| t.is_dir()) {
                walk(root, &path, out);
            }
        }
    }
    let mut out = BTreeSet::new();
    walk(root, root, &mut out);
    out
}

/// The `lathe-avc` entry of the chroot's passwd: its fields.
fn passwd_entry(root: &Path) -> Vec<String> {
    let passwd = std::fs::read_to_string(root.join("etc/passwd")).unwrap_or_else(|e| panic!("{e}"));
    passwd
        .lines()
        .find(|l| l.starts_with("lathe-avc:"))
        .unwrap_or_else(|| panic!("postinst made no lathe-avc user:\n{passwd}"))
        .split(':')
        .map(String::from)
        .collect()
}

/// Whether `path` is there (a link is looked at, not followed: it points into the chroot).
fn present(path: &Path) -> bool {
    path.symlink_metadata().is_ok()
}

/// Installs, checks, reinstalls and purges the package in a fresh copy of the base root.
fn check_install_and_purge(deb: &Path, files: &[String], depends: &[String]) {
    let base = base_root(depends);
    let root = target_dir().join("deb-chroot/run");
    remove_tree(&root);
    stdout_of(
        Command::new("cp")
            .args(["-a", "--reflink=auto"])
            .arg(&base)
            .arg(&root),
    );
    let proc_mount = ProcMount::new(&root);
    let before = paths(&root);
    std::fs::copy(deb, root.join("tmp/lathe-avc.deb")).unwrap_or_else(|e| panic!("{e}"));
    // As the README installs it. The dependencies are in the base, and the base has no package
    // lists, so apt downloads nothing. No pty in the chroot for dpkg's log.
    eprintln!(
        "{}",
        stdout_of(&mut in_root(
            &root,
            None,
            &[
                "apt-get",
                "install",
                "-y",
                "-o",
                "Dpkg::Use-Pty=0",
                "/tmp/lathe-avc.deb"
            ],
        ))
    );

    // The user and the state directory, as the units name them; nothing enabled.
    let user = passwd_entry(&root);
    let uid: u32 = user[2]
        .parse()
        .unwrap_or_else(|e| panic!("uid {}: {e}", user[2]));
    assert!(uid < 1000, "not a system user: {user:?}");
    assert_eq!(user[5], "/var/lib/lathe-avc", "{user:?}");
    assert_eq!(user[6], "/usr/sbin/nologin", "{user:?}");
    let group = std::fs::read_to_string(root.join("etc/group")).unwrap_or_default();
    assert!(
        group
            .lines()
            .any(|l| l.starts_with(&format!("lathe-avc:x:{}:", user[3]))),
        "{group}"
    );
    let state = std::fs::metadata(root.join("var/lib/lathe-avc"))
        .unwrap_or_else(|e| panic!("/var/lib/lathe-avc: {e}"));
    use std::os::unix::fs::MetadataExt;
    assert_eq!(
        (state.uid(), state.is_dir()),
        (uid, true),
        "/var/lib/lathe-avc"
    );
    for unit in UNITS {
        let text = std::fs::read_to_string(root.join(UNIT_DIR).join(unit))
            .unwrap_or_else(|e| panic!("{unit}: {e}"));
        for key in [
            "User=lathe-avc",
            "Group=lathe-avc",
            "StateDirectory=lathe-avc",
            "ExecStart=/usr/bin/lathe-avc ",
        ] {
            assert!(text.contains(key), "{unit} lacks {key}");
        }
        assert!(
            !present(
                &root
                    .join("etc/systemd/system/multi-user.target.wants")
                    .join(unit)
            ),
            "installing enabled {unit}"
        );
    }

    // The installed units and configuration.
    let unit_paths: Vec<String> = UNITS.iter().map(|u| format!("/{UNIT_DIR}/{u}")).collect();
    let verify = output(&mut in_root(
        &root,
        None,
        &[
            &["systemd-analyze", "verify"],
            unit_paths
                .iter()
                .map(String::as_str)
                .collect::<Vec<_>>()
                .as_slice(),
        ]
        .concat(),
    ));
    let said = String::from_utf8_lossy(&verify.stderr);
    assert!(
        verify.status.success(),
        "systemd-analyze verify in the chroot failed:\n{said}"
    );
    let ours: Vec<&str> = said
        .lines()
        .filter(|l| UNITS.iter().any(|u| l.contains(u)))
        .collect();
    assert!(
        ours.is_empty(),
        "systemd-analyze verify warns about the units:\n{}",
        ours.join("\n")
    );
    let ids = format!("{uid}:{}", user[3]);
    let check = stdout_of(&mut in_root(
        &root,
        Some(&ids),
        &["/usr/bin/lathe-avc", "check", "--config", CONFIG],
    ));
    assert!(
        check.starts_with(&format!("{CONFIG}: ok")),
        "lathe-avc check:\n{check}"
    );
    assert!(
        check.contains("socketcan"),
        "not the CAN configuration:\n{check}"
    );

    // Installing again (an upgrade's postinst) keeps the user; then the shop's data and an
    // enabled daemon, which purge must keep and unlink.
    stdout_of(&mut in_root(
        &root,
        None,
        &["dpkg", "-i", "/tmp/lathe-avc.deb"],
    ));
    assert_eq!(passwd_entry(&root), user, "reinstalling changed the user");
    stdout_of(&mut in_root(
        &root,
        None,
        &["systemctl", "enable", "lathe-avc.service"],
    ));
    assert!(present(&root.join(
        "etc/systemd/system/multi-user.target.wants/lathe-avc.service"
    )));
    let kept = [
        "var/lib/lathe-avc/commissioning/plant.toml",
        "etc/lathe-avc/commissioning/plant.toml",
    ];
    for file in kept {
        let path = root.join(file);
        std::fs::create_dir_all(path.parent().unwrap_or(&root)).unwrap_or_else(|e| panic!("{e}"));
        std::fs::write(&path, "# commissioned\n").unwrap_or_else(|e| panic!("{e}"));
    }
    let purge = stdout_of(&mut in_root(&root, None, &["dpkg", "--purge", PACKAGE]));
    eprintln!("{purge}");
    assert!(
        purge.contains("kept /var/lib/lathe-avc"),
        "purge does not say where the state is:\n{purge}"
    );
    let status = output(&mut in_root(
        &root,
        None,
        &["dpkg-query", "-W", "-f=${db:Status-Status}", PACKAGE],
    ));
    let status = String::from_utf8_lossy(&status.stdout);
    assert!(
        status.is_empty() || status == "not-installed",
        "after purge: {status}"
    );
    for file in files {
        assert!(!present(&root.join(file)), "purge left {file}");
    }
    for file in kept {
        assert!(root.join(file).exists(), "purge removed the shop's {file}");
    }
    let left: Vec<PathBuf> = paths(&root).difference(&before).cloned().collect();
    eprintln!("deb: left after purge: {left:?}");
    let expected_left = |p: &Path| {
        [
            "var/lib/lathe-avc",
            "etc/lathe-avc",
            "etc/systemd/system/multi-user.target.wants",
        ]
        .iter()
        .any(|k| p.starts_with(k))
            || ["etc/passwd-", "etc/group-", "etc/shadow-", "etc/gshadow-"]
                .iter()
                .any(|b| p == Path::new(b))
    };
    let unexpected: Vec<&PathBuf> = left.iter().filter(|p| !expected_left(p)).collect();
    assert!(unexpected.is_empty(), "purge left {unexpected:?}");
    assert!(
        !present(&root.join("etc/systemd/system/multi-user.target.wants/lathe-avc.service")),
        "purge left the enabled unit's link"
    );
    drop(proc_mount);
    remove_tree(&root);
}

#[test]
fn the_package_builds_lints_installs_and_purges() {
    let started = Instant::now();
    let lap = |what: &str| eprintln!("deb: {what} after {:.1} s", started.elapsed().as_secs_f64());
    let deb = build_package();
    let size = std::fs::metadata(&deb).map(|m| m.len()).unwrap_or(0);
    lap(&format!("built {} ({size} bytes)", deb.display()));
    let depends = check_control(&deb);
    let files = check_contents(&deb);
    check_lintian(&deb);
    lap("linted");
    check_install_and_purge(&deb, &files, &depends);
    lap("installed, checked and purged");
}
