//! The configuration's identity and paths (issue 25, item 6): one SHA-256 over the
//! configuration as loaded (the main file and every file it pulls in, in order), printed by
//! `check` and carried by the daemon's run summary (the gateway serves it too:
//! tests/gateway.rs); every path resolved relative to the file that names it.

use crate::common;

use lathe_avc::config::{LoadedConfig, load_file};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const SIM: &str = include_str!("../../configs/sim.toml");

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("lathe-avc-identity-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    dir
}

fn write(path: &Path, text: &str) {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).unwrap_or_else(|e| panic!("{e}"));
    }
    std::fs::write(path, text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

fn load(path: &Path) -> LoadedConfig {
    load_file(path).unwrap_or_else(|e| panic!("{e}"))
}

fn plant(stiffness: &str) -> String {
    format!("[axes.radial.tool]\nstiffness_N_per_m = {stiffness}\n")
}

/// sim.toml (on its own telemetry service) that includes `plant.toml`.
fn machine(dir: &Path, name: &str) -> PathBuf {
    let service = format!("\"lathe-avc-test/{}/identity-{name}\"", std::process::id());
    let text = common::sim_text_with(&[
        ("missed_deadline_streak", "1000000"),
        ("service_name", &service),
    ]);
    let main = dir.join("machine.toml");
    write(&main, &format!("include = [\"plant.toml\"]\n{text}"));
    main
}

#[test]
fn one_file_has_the_sha256_of_its_text() {
    let dir = scratch("one");
    let path = dir.join("sim.toml");
    write(&path, SIM);
    let loaded = load(&path);
    assert_eq!(
        loaded.identity.sha256,
        lathe_gateway::sha256_hex(SIM.as_bytes())
    );
    assert_eq!(
        loaded.identity.files,
        vec![format!("main: {}", path.display())]
    );
}

#[test]
fn changing_an_included_file_changes_the_identity_check_prints() {
    let dir = scratch("include");
    let main = machine(&dir, "include");
    write(&dir.join("plant.toml"), &plant("1.68e7"));
    let first = load(&main);
    let main_text = std::fs::read_to_string(&main).unwrap_or_else(|e| panic!("{e}"));
    assert_ne!(
        first.identity.sha256,
        lathe_gateway::sha256_hex(main_text.as_bytes()),
        "the include is covered"
    );
    assert_eq!(first.identity.files.len(), 2, "{:?}", first.identity.files);
    assert!(
        first.identity.files[1].starts_with("include: "),
        "{:?}",
        first.identity.files
    );
    let summary = lathe_avc::commands::check::run(&first).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        summary.contains(&format!(
            "identity: sha256 {} of 2 files",
            first.identity.sha256
        )),
        "{summary}"
    );
    // The machine re-commissioned: the included plant changes, the main file does not.
    write(&dir.join("plant.toml"), &plant("1.69e7"));
    let second = load(&main);
    assert_ne!(second.identity.sha256, first.identity.sha256);
    let summary = lathe_avc::commands::check::run(&second).unwrap_or_else(|e| panic!("{e}"));
    assert!(summary.contains(&second.identity.sha256), "{summary}");
    // Text moved from one file's end to the next file's start is a change too: the frames keep
    // the files apart (a plain concatenation would not see it).
    write(
        &dir.join("plant.toml"),
        &format!("# moved\n{}", plant("1.69e7")),
    );
    let moved_into_plant = load(&main).identity.sha256;
    write(&main, &format!("{main_text}# moved\n"));
    write(&dir.join("plant.toml"), &plant("1.69e7"));
    assert_ne!(load(&main).identity.sha256, moved_into_plant);
}

#[test]
fn the_run_summary_carries_the_identity() {
    let dir = scratch("run");
    let main = machine(&dir, "run");
    write(&dir.join("plant.toml"), &plant("1.68e7"));
    let summary_path = dir.join("run.json");
    let out = Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(["run", "--duration-s", "0.1", "--summary"])
        .arg(&summary_path)
        .arg("--config")
        .arg(&main)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("spawn: {e}"));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&summary_path).unwrap_or_else(|e| panic!("{e}"));
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
    let loaded = load(&main);
    assert_eq!(summary["config_sha256"], loaded.identity.sha256.as_str());
    assert_eq!(summary["config_files"].as_array().map(Vec::len), Some(2));
}

#[test]
fn a_force_model_file_is_part_of_the_identity() {
    let dir = scratch("force");
    let model = "sample_rate_hz = 10000.0\na = [[0.5]]\nb = [[3.0]]\nc = [[3.0]]\nd = [[0.0]]\nstatic_force_N = 8.0\n";
    write(&dir.join("models/radial-force.toml"), model);
    write(
        &dir.join("plant.toml"),
        "[axes.radial]\nforce_model_file = \"models/radial-force.toml\"\n",
    );
    let main = dir.join("machine.toml");
    write(
        &main,
        &format!(
            "include = [\"plant.toml\"]\n{}",
            without_radial_force_table()
        ),
    );
    let first = load(&main);
    assert_eq!(first.identity.files.len(), 3, "{:?}", first.identity.files);
    write(
        &dir.join("models/radial-force.toml"),
        &model.replace("3.0]]\nc", "3.5]]\nc"),
    );
    assert_ne!(load(&main).identity.sha256, first.identity.sha256);
}

/// sim.toml without its inline radial force-model table.
fn without_radial_force_table() -> String {
    common::without_table(SIM, "[axes.radial.force_model]")
}

#[test]
fn every_path_is_relative_to_the_file_that_names_it_and_check_prints_it() {
    let dir = scratch("paths");
    // The included file lives in its own directory and names a force model next to it.
    let model = "sample_rate_hz = 10000.0\na = [[0.5]]\nb = [[3.0]]\nc = [[3.0]]\nd = [[0.0]]\n";
    write(&dir.join("plant/radial-force.toml"), model);
    write(
        &dir.join("plant/plant.toml"),
        "[axes.radial]\nforce_model_file = \"radial-force.toml\"\n[gateway]\nusers_file = \"gateway-users\"\n",
    );
    let main = dir.join("etc/machine.toml");
    let text = without_radial_force_table().replacen(
        "[telemetry]",
        "[gateway]\nstate_dir = \"state\"\npki_dir = \"/var/lib/elsewhere/pki\"\nlobes_report = \"commission/report.json\"\n\n[telemetry]",
        1,
    );
    write(
        &main,
        &format!("include = [\"../plant/plant.toml\"]\n{text}"),
    );
    let loaded = load(&main);
    let etc = dir.join("etc");
    let plant_dir = etc.join("../plant");
    let g = &loaded.config.gateway;
    assert_eq!(g.state_dir, etc.join("state"), "relative to the main file");
    assert_eq!(
        g.pki_dir,
        PathBuf::from("/var/lib/elsewhere/pki"),
        "absolute as written"
    );
    assert_eq!(
        g.users_file,
        Some(plant_dir.join("gateway-users")),
        "relative to the include"
    );
    assert_eq!(
        g.lobes_report,
        Some(etc.join("commission/report.json")),
        "relative to the main file"
    );
    assert_eq!(
        loaded.config.axes.radial.force_model_file,
        Some(plant_dir.join("radial-force.toml"))
    );
    assert_eq!(
        loaded.config.axes.radial.force_model().map(|f| f.b.clone()),
        Some(vec![vec![3.0]])
    );
    let summary = lathe_avc::commands::check::run(&loaded).unwrap_or_else(|e| panic!("{e}"));
    for line in [
        format!(
            "  include.0 = ../plant/plant.toml -> {} (",
            plant_dir.join("plant.toml").display()
        ),
        format!(
            "  axes.radial.force_model_file = radial-force.toml -> {} (in {})",
            plant_dir.join("radial-force.toml").display(),
            plant_dir.join("plant.toml").display()
        ),
        format!(
            "  gateway.state_dir = state -> {} (in {})",
            etc.join("state").display(),
            main.display()
        ),
        format!(
            "  gateway.users_file = gateway-users -> {} (in {})",
            plant_dir.join("gateway-users").display(),
            plant_dir.join("plant.toml").display()
        ),
        "  gateway.pki_dir = /var/lib/elsewhere/pki -> /var/lib/elsewhere/pki (in".to_string(),
    ] {
        assert!(summary.contains(&line), "no line {line:?} in\n{summary}");
    }
}

#[test]
fn the_gateways_default_paths_are_reported_as_defaults() {
    let loaded = common::default_config();
    let state = loaded
        .paths
        .iter()
        .find(|p| p.key == "gateway.state_dir")
        .unwrap_or_else(|| panic!("{:?}", loaded.paths));
    assert_eq!(state.named_in, None);
    assert_eq!(state.resolved, PathBuf::from("/var/lib/lathe-avc/gateway"));
}
