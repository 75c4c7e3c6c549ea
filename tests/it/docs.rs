//! The README carries the CAN protocol verbatim (hal/src/can/PROTOCOL.md is its source, also
//! shown in the rustdoc), names every subcommand the binary has, and gives the test command .ci/run runs.

#[test]
fn the_readme_carries_the_can_protocol_verbatim() {
    let readme = include_str!("../../README.md");
    let protocol = include_str!("../../hal/src/can/PROTOCOL.md").trim();
    assert!(
        readme.contains(protocol),
        "README.md's CAN section differs from hal/src/can/PROTOCOL.md: paste it again"
    );
}

#[test]
fn the_readme_documents_every_subcommand() {
    let readme = include_str!("../../README.md");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .arg("--help")
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let help = String::from_utf8_lossy(&out.stdout);
    let commands: Vec<&str> = help
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .collect();
    assert!(commands.len() >= 10, "parsed {commands:?} from --help");
    for c in commands {
        assert!(
            readme.contains(&format!("| `{c}")),
            "README's command table lacks `{c}`"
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
