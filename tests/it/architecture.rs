//! The crates' dependency direction, on the graph cargo resolves: what runs on the control
//! thread (lathe-control) pulls in no plotting, terminal, command-line, configuration-file or
//! telemetry-transport crate, and the telemetry and design crates stay on their side of the line;
//! inside the app, the top-level modules of src/ use each other without cycles.
//! README "How the code is laid out" draws the graph.

use crate::common::cargo_graph::{Graph, reachable, workspace_graph};
use std::collections::BTreeSet;

/// A crate and the crates it must never depend on, directly or through others.
struct Rule {
    krate: &'static str,
    never: &'static [&'static str],
}

const RULES: &[Rule] = &[
    Rule {
        krate: "lathe-control",
        never: &[
            "plotters",
            "ratatui",
            "crossterm",
            "iceoryx2",
            "toml",
            "serde_json",
            "clap",
            "lathe-design",
            "lathe-telemetry",
            "lathe-avc",
            "lathe-gateway",
            "async-opcua",
            "tokio",
        ],
    },
    Rule {
        krate: "lathe-telemetry",
        never: &[
            "lathe-design",
            "plotters",
            "ratatui",
            "crossterm",
            "clap",
            "lathe-avc",
            "lathe-gateway",
            "async-opcua",
            "tokio",
        ],
    },
    // The OPC UA gateway: off the control thread's side of the line, no design numerics, no
    // terminal or command line (the app's `gateway` command is thin). It reaches lathe-hal only
    // through lathe-telemetry's and lathe-control's types (the sample, the states), never
    // directly (DIRECT_RULES): it never opens the CAN bus or drives an actuator.
    Rule {
        krate: "lathe-gateway",
        never: &[
            "lathe-design",
            "plotters",
            "ratatui",
            "crossterm",
            "clap",
            "lathe-avc",
        ],
    },
    Rule {
        krate: "lathe-design",
        never: &[
            "iceoryx2",
            "ratatui",
            "crossterm",
            "clap",
            "toml",
            "lathe-telemetry",
            "lathe-avc",
        ],
    },
    // Identification, spectra and the DAQ reader: numerics for the app's commands, which keep
    // the figures, the command line and the telemetry (issue #23, item 2).
    Rule {
        krate: "lathe-identify",
        never: &[
            "plotters",
            "clap",
            "iceoryx2",
            "ratatui",
            "crossterm",
            "lathe-avc",
            "lathe-control",
            "lathe-telemetry",
            "lathe-gateway",
            "async-opcua",
            "tokio",
        ],
    },
    Rule {
        krate: "lathe-hal",
        never: &[
            "lathe-control",
            "lathe-design",
            "lathe-telemetry",
            "lathe-avc",
            "lathe-gateway",
            "async-opcua",
            "tokio",
        ],
    },
];

/// A crate and the crates it must not name as its own dependencies.
const DIRECT_RULES: &[Rule] = &[Rule {
    krate: "lathe-gateway",
    never: &["lathe-hal", "socketcan"],
}];

/// What breaks the rules, one line each with the path that does it; a rule about a crate the
/// graph does not have is a violation too (a renamed crate must not pass silently).
fn violations(graph: &Graph, rules: &[Rule]) -> Vec<String> {
    let mut out = Vec::new();
    for rule in rules {
        if !graph.contains_key(rule.krate) {
            out.push(format!("{} is not in the dependency graph", rule.krate));
            continue;
        }
        let reach = reachable(graph, rule.krate);
        for forbidden in rule.never {
            if let Some(path) = reach.get(*forbidden) {
                out.push(format!(
                    "{} depends on {forbidden}: {}",
                    rule.krate,
                    path.join(" -> ")
                ));
            }
        }
    }
    out
}

#[test]
fn the_crates_depend_only_in_the_allowed_direction() {
    let graph = workspace_graph();
    let mut bad = violations(&graph, RULES);
    for rule in DIRECT_RULES {
        let direct = graph.get(rule.krate);
        assert!(
            direct.is_some(),
            "{} is not in the dependency graph",
            rule.krate
        );
        for forbidden in rule.never {
            if direct.is_some_and(|d| d.contains(*forbidden)) {
                bad.push(format!("{} depends directly on {forbidden}", rule.krate));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "dependency rules broken:\n{}",
        bad.join("\n")
    );
    // The app sits on top of all of them.
    let app = reachable(&graph, "lathe-avc");
    for krate in ["lathe-control", "lathe-telemetry", "lathe-hal", "lathe-identify"] {
        assert!(app.contains_key(krate), "lathe-avc does not use {krate}");
    }
}

#[test]
fn the_check_flags_a_forbidden_dependency_and_names_its_path() {
    let edge = |a: &str, b: &[&str]| (a.to_string(), b.iter().map(|s| s.to_string()).collect());
    let graph: Graph = [
        edge("lathe-control", &["lathe-hal", "helper"]),
        edge("helper", &["iceoryx2"]),
        edge("lathe-hal", &[]),
        edge("iceoryx2", &[]),
    ]
    .into_iter()
    .collect();
    let rules = [Rule {
        krate: "lathe-control",
        never: &["iceoryx2", "ratatui"],
    }];
    assert_eq!(
        violations(&graph, &rules),
        ["lathe-control depends on iceoryx2: lathe-control -> helper -> iceoryx2"]
    );
    // The same graph without the bad edge passes.
    let mut good = graph.clone();
    good.insert("helper".into(), BTreeSet::new());
    assert!(violations(&good, &rules).is_empty());
    // A rule about a crate that is gone fails rather than passing silently.
    let missing = [Rule {
        krate: "lathe-gone",
        never: &[],
    }];
    assert_eq!(violations(&good, &missing).len(), 1);
}

/// The app's top-level modules (`src/<name>.rs` or `src/<name>/`) and the others each one names
/// as `crate::<other>` outside comments.
fn app_module_graph() -> Graph {
    fn walk(dir: &std::path::Path, files: &mut Vec<std::path::PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
            let path = entry.unwrap_or_else(|e| panic!("{e}")).path();
            if path.is_dir() {
                walk(&path, files);
            } else if path.extension().is_some_and(|e| e == "rs") {
                files.push(path);
            }
        }
    }
    let src = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/src"));
    let mut files = Vec::new();
    walk(src, &mut files);
    let mut graph = Graph::new();
    for file in files {
        let rel = file.strip_prefix(src).unwrap_or(&file);
        let top = rel
            .components()
            .next()
            .map(|c| {
                c.as_os_str()
                    .to_string_lossy()
                    .trim_end_matches(".rs")
                    .to_string()
            })
            .unwrap_or_default();
        if top == "lib" || top == "main" {
            continue;
        }
        let text = std::fs::read_to_string(&file).unwrap_or_else(|e| panic!("{e}"));
        let deps = graph.entry(top.clone()).or_default();
        for line in text.lines().filter(|l| !l.trim_start().starts_with("//")) {
            for (i, _) in line.match_indices("crate::") {
                let name: String = line[i + "crate::".len()..]
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect();
                if !name.is_empty() && name != top {
                    deps.insert(name);
                }
            }
        }
    }
    graph
}

/// The modules that reach themselves, each with one cycle through it.
fn cycles(graph: &Graph) -> Vec<String> {
    graph
        .keys()
        .filter_map(|m| {
            let path = reachable(graph, m).remove(m)?;
            Some(format!("{m} -> {}", path[1..].join(" -> ")))
        })
        .collect()
}

#[test]
fn the_app_modules_have_no_cycles() {
    let graph = app_module_graph();
    assert!(graph.contains_key("cli") && graph.contains_key("commands"));
    let found = cycles(&graph);
    assert!(
        found.is_empty(),
        "module cycles in src/:\n{}",
        found.join("\n")
    );
}

#[test]
fn the_cycle_check_finds_a_cycle() {
    let edge = |a: &str, b: &[&str]| (a.to_string(), b.iter().map(|s| s.to_string()).collect());
    let graph: Graph = [
        edge("cli", &["commands", "cli_args"]),
        edge("commands", &["cli", "cli_args"]),
        edge("cli_args", &[]),
    ]
    .into_iter()
    .collect();
    assert_eq!(
        cycles(&graph),
        ["cli -> commands -> cli", "commands -> cli -> commands"]
    );
    let mut good = graph.clone();
    good.insert("commands".into(), ["cli_args".to_string()].into());
    assert!(cycles(&good).is_empty());
}

/// The non-comment lines of every `.rs` file under `dir`, with the file's path relative to the
/// crate.
fn code_files(dir: &str) -> Vec<(String, Vec<String>)> {
    fn walk(dir: &std::path::Path, files: &mut Vec<std::path::PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
            let path = entry.unwrap_or_else(|e| panic!("{e}")).path();
            if path.is_dir() {
                walk(&path, files);
            } else if path.extension().is_some_and(|e| e == "rs") {
                files.push(path);
            }
        }
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    walk(&root.join(dir), &mut files);
    files.sort();
    files
        .into_iter()
        .map(|f| {
            let text = std::fs::read_to_string(&f).unwrap_or_else(|e| panic!("{e}"));
            let rel = f.strip_prefix(root).unwrap_or(&f).display().to_string();
            let code = text
                .lines()
                .filter(|l| !l.trim_start().starts_with("//"))
                .map(str::to_string)
                .collect();
            (rel, code)
        })
        .collect()
}

/// Issue #23: the backend is chosen in one room. Outside `src/config/backend/` (the room) only
/// the schema names the `hal.backend` type; the rest of the app asks the room.
#[test]
fn the_backend_is_chosen_in_the_backend_room_alone() {
    let naming: Vec<String> = code_files("src")
        .into_iter()
        .filter(|(path, code)| {
            !path.starts_with("src/config/backend/")
                && code
                    .iter()
                    .any(|l| l.contains("HalBackend") || l.contains(".hal.backend"))
        })
        .map(|(path, _)| path)
        .collect();
    assert_eq!(naming, ["src/config/schema/daemon.rs"]);
}
/// Issue #23: lathe-hal's core (the `Hal` trait and its errors) names no backend.
#[test]
fn the_hal_core_names_no_backend() {
    for file in ["hal/src/lib.rs", "hal/src/error.rs"] {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/").to_string() + file)
            .unwrap_or_else(|e| panic!("{file}: {e}"));
        let code: Vec<&str> = text
            .lines()
            .filter(|l| !l.trim_start().starts_with("//"))
            .filter(|l| l.contains("can::") || l.contains("Can(") || l.contains("can_"))
            .collect();
        assert!(code.is_empty(), "{file} names the CAN backend: {code:#?}");
    }
}

