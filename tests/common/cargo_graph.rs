//! The workspace's resolved dependency graph from `cargo metadata`, for the tests that hold the
//! crates to their dependency rules (tests/it/architecture.rs, tests/subscribers.rs).

use std::collections::{BTreeMap, BTreeSet};

/// Package name -> the names of its normal (not dev, not build) dependencies.
pub type Graph = BTreeMap<String, BTreeSet<String>>;

/// The resolved graph of this workspace, from `cargo metadata` (panics with cargo's message:
/// a test failure, not a user path).
pub fn workspace_graph() -> Graph {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml");
    let out = std::process::Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--manifest-path",
            manifest,
        ])
        .output()
        .unwrap_or_else(|e| panic!("cargo metadata: {e}"));
    assert!(
        out.status.success(),
        "cargo metadata failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value =
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("cargo metadata: {e}"));
    graph_of(&meta)
}

/// The normal-dependency edges of a `cargo metadata` document, by package name.
fn graph_of(meta: &serde_json::Value) -> Graph {
    let name_of: BTreeMap<&str, &str> = meta["packages"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|p| Some((p["id"].as_str()?, p["name"].as_str()?)))
        .collect();
    let mut graph = Graph::new();
    for node in meta["resolve"]["nodes"].as_array().into_iter().flatten() {
        let Some(name) = node["id"].as_str().and_then(|id| name_of.get(id)) else {
            continue;
        };
        let deps = graph.entry(name.to_string()).or_default();
        for dep in node["deps"].as_array().into_iter().flatten() {
            let normal = dep["dep_kinds"]
                .as_array()
                .into_iter()
                .flatten()
                .any(|k| k["kind"].is_null());
            if let (true, Some(d)) = (normal, dep["pkg"].as_str().and_then(|p| name_of.get(p))) {
                deps.insert(d.to_string());
            }
        }
    }
    graph
}

/// Every package `krate` reaches through normal dependencies, with one path to each.
pub fn reachable(graph: &Graph, krate: &str) -> BTreeMap<String, Vec<String>> {
    let mut seen: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut stack = vec![vec![krate.to_string()]];
    while let Some(path) = stack.pop() {
        let last = path.last().cloned().unwrap_or_default();
        for dep in graph.get(&last).into_iter().flatten() {
            if !seen.contains_key(dep) {
                let mut p = path.clone();
                p.push(dep.clone());
                seen.insert(dep.clone(), p.clone());
                stack.push(p);
            }
        }
    }
    seen
}
