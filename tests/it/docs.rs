//! The guide's CAN chapter (docs/src/can.md) carries the CAN protocol verbatim
//! (hal/src/can/PROTOCOL.md is its source, also shown in the rustdoc), its command reference
//! names every subcommand the binary has, and the README gives the test command .ci/run runs.
//! The man pages, completions and the guide's two generated references in docs/ are what
//! `lathe-avc generate-docs` makes.

use std::path::{Path, PathBuf};

#[test]
fn the_guide_carries_the_can_protocol_verbatim() {
    let chapter = include_str!("../../docs/src/can.md");
    let protocol = include_str!("../../hal/src/can/PROTOCOL.md").trim();
    assert!(
        chapter.contains(protocol),
        "docs/src/can.md differs from hal/src/can/PROTOCOL.md: paste it again"
    );
}

/// The subcommands `lathe-avc --help` lists (without `help`).
fn subcommands() -> Vec<String> {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .arg("--help")
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let help = String::from_utf8_lossy(&out.stdout);
    let commands: Vec<String> = help
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .map(str::to_string)
        .collect();
    assert!(commands.len() >= 10, "parsed {commands:?} from --help");
    commands
}

#[test]
fn the_command_reference_documents_every_subcommand() {
    let commands = include_str!("../../docs/src/commands.md");
    for c in subcommands() {
        assert!(
            commands.contains(&format!("| `{c}")),
            "the command table of docs/src/commands.md lacks `{c}`"
        );
    }
}

/// CI runs exactly the test command the README gives a new user (its Quick start block).
#[test]
fn ci_runs_the_readme_test_command() {
    let readme = include_str!("../../README.md");
    let ci = include_str!("../../.ci/run");
    let command = readme
        .lines()
        .find(|l| l.starts_with("cargo test "))
        .unwrap_or_else(|| panic!("README has no `cargo test` line"));
    let ci_commands: Vec<&str> = ci
        .lines()
        .map(str::trim)
        .filter(|l| l.starts_with("cargo "))
        .collect();
    assert_eq!(
        ci_commands,
        [command],
        ".ci/run runs {ci_commands:?}, README says {command:?}"
    );
    assert!(command.contains("--no-fail-fast"), "{command}");
}

/// The files under `dir`, relative to it, sorted.
fn tree(dir: &Path) -> Vec<PathBuf> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<PathBuf>) {
        let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        for entry in entries {
            let path = entry.unwrap_or_else(|e| panic!("{e}")).path();
            if path.is_dir() {
                walk(root, &path, out);
            } else if let Ok(relative) = path.strip_prefix(root) {
                out.push(relative.to_path_buf());
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

/// docs/man, docs/completions and the guide's generated references (docs/src/reference: every
/// command's help, every configuration key of the schema) are exactly what `generate-docs`
/// writes: each generated file is committed with the same bytes, nothing else is there, and
/// every subcommand has its page.
#[test]
fn the_committed_man_pages_completions_and_references_are_generated() {
    const REGENERATE: &str = "regenerate them: cargo run --release -- generate-docs --out docs";
    let dir = std::env::temp_dir().join(format!("lathe-avc-docs-{}", std::process::id()));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(["generate-docs", "--out"])
        .arg(&dir)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(
        out.status.success(),
        "generate-docs failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let docs = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs");
    let generated = tree(&dir);
    for page in subcommands()
        .iter()
        .map(|c| format!("man/lathe-avc-{c}.1"))
        .chain([
            "man/lathe-avc.1".into(),
            "completions/lathe-avc.bash".into(),
            "src/reference/commands.md".into(),
            "src/reference/configuration-keys.md".into(),
        ])
    {
        assert!(
            generated.contains(&PathBuf::from(&page)),
            "generate-docs wrote no {page}: {generated:?}"
        );
    }
    for file in &generated {
        let made = std::fs::read(dir.join(file)).unwrap_or_else(|e| panic!("{e}"));
        let committed = std::fs::read(docs.join(file))
            .unwrap_or_else(|e| panic!("docs/{} is missing ({e}); {REGENERATE}", file.display()));
        assert!(
            made == committed,
            "docs/{} differs from what generate-docs makes; {REGENERATE}",
            file.display()
        );
    }
    for sub in ["man", "completions", "src/reference"] {
        for file in tree(&docs.join(sub)) {
            let file = Path::new(sub).join(file);
            assert!(
                generated.contains(&file),
                "docs/{} is not generated any more: remove it (git rm), then {REGENERATE}",
                file.display()
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
