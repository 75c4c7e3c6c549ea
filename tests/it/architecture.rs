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
            "lathe-identify",
            "lathe-commission",
            "lathe-plot",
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
            "lathe-commission",
            "lathe-plot",
            "lathe-identify",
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
            "lathe-commission",
            "lathe-plot",
            "lathe-identify",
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
            "lathe-commission",
            "lathe-plot",
            "lathe-identify",
            "plotters",
        ],
    },
    // Identification, spectra and the DAQ reader: numerics for the app's commands, which keep
    // the figures, the command line and the telemetry (issue #23, item 2).
    Rule {
        krate: "lathe-identify",
        never: &[
            "plotters",
            "lathe-plot",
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
    // The commissioning numerics (excitation, FRF, plant fit, compliances, noise floor): the
    // app's `commission` runs them through the HAL and writes their report and figures.
    Rule {
        krate: "lathe-commission",
        never: &[
            "plotters",
            "lathe-plot",
            "clap",
            "toml",
            "iceoryx2",
            "ratatui",
            "crossterm",
            "lathe-avc",
            "lathe-telemetry",
            "lathe-gateway",
            "async-opcua",
            "tokio",
        ],
    },
    // The figures: traces in, PNG and SVG out; nothing of the lathe.
    Rule {
        krate: "lathe-plot",
        never: &[
            "clap",
            "toml",
            "iceoryx2",
            "ratatui",
            "crossterm",
            "lathe-avc",
            "lathe-hal",
            "lathe-control",
            "lathe-design",
            "lathe-identify",
            "lathe-commission",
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
            "lathe-commission",
            "lathe-plot",
            "lathe-identify",
            "plotters",
            "clap",
            "iceoryx2",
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
    for krate in [
        "lathe-control",
        "lathe-telemetry",
        "lathe-hal",
        "lathe-identify",
        "lathe-commission",
        "lathe-plot",
    ] {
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

/// Every `.rs` file below `dir`, into `files`.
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

/// The app's top-level modules (`src/<name>.rs` or `src/<name>/`) and the others each one names
/// as `crate::<other>` outside comments.
fn app_module_graph() -> Graph {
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
        let text =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/").to_string() + file)
                .unwrap_or_else(|e| panic!("{file}: {e}"));
        let code: Vec<&str> = text
            .lines()
            .filter(|l| !l.trim_start().starts_with("//"))
            .filter(|l| l.contains("can::") || l.contains("Can(") || l.contains("can_"))
            .collect();
        assert!(code.is_empty(), "{file} names the CAN backend: {code:#?}");
    }
}

/// The longest a function may be outside tests, lines from its `fn` to its closing brace
/// (issue #23, item 4): one job each.
const MAX_FUNCTION_LINES: usize = 80;

/// Functions allowed to be longer for now, each with why (file, function).
const LONG_FUNCTION_ALLOWED: &[(&str, &str)] = &[];

/// `text` with comments, string and character literals blanked (their newlines kept), so
/// that the braces left are the code's.
fn code_only(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    let keep_newlines = |out: &mut String, s: &[u8]| {
        out.extend(s.iter().filter(|&&c| c == b'\n').map(|_| '\n'));
    };
    while i < b.len() {
        let rest = &b[i..];
        let ident_before = i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
        if rest.starts_with(b"//") {
            i += rest.iter().position(|&c| c == b'\n').unwrap_or(rest.len());
        } else if rest.starts_with(b"/*") {
            let end = rest[2..]
                .windows(2)
                .position(|w| w == b"*/")
                .map_or(rest.len(), |p| p + 4);
            keep_newlines(&mut out, &rest[..end]);
            i += end;
        } else if !ident_before && (rest.starts_with(b"r\"") || rest.starts_with(b"r#")) {
            let hashes = rest[1..].iter().take_while(|&&c| c == b'#').count();
            let open = 1 + hashes;
            if rest.get(open) != Some(&b'"') {
                out.push('r');
                i += 1;
                continue;
            }
            let mut close = vec![b'"'];
            close.extend(std::iter::repeat_n(b'#', hashes));
            let end = rest[open + 1..]
                .windows(close.len())
                .position(|w| w == close.as_slice())
                .map_or(rest.len(), |p| open + 1 + p + close.len());
            keep_newlines(&mut out, &rest[..end]);
            out.push_str("\"\"");
            i += end;
        } else if rest[0] == b'"' {
            let mut j = 1;
            while j < rest.len() && rest[j] != b'"' {
                j += if rest[j] == b'\\' { 2 } else { 1 };
            }
            let end = (j + 1).min(rest.len());
            keep_newlines(&mut out, &rest[..end]);
            out.push_str("\"\"");
            i += end;
        } else if rest[0] == b'\'' {
            // A character literal ('{', '\n', '\u{7b}'), not a lifetime ('a).
            let len = if rest.get(1) == Some(&b'\\') {
                rest[2..].iter().position(|&c| c == b'\'').map(|p| p + 3)
            } else {
                let ch = text[i + 1..].chars().next().map_or(1, char::len_utf8);
                (rest.get(1 + ch) == Some(&b'\'')).then_some(ch + 2)
            };
            match len {
                Some(len) => {
                    out.push_str("' '");
                    i += len;
                }
                None => {
                    out.push('\'');
                    i += 1;
                }
            }
        } else {
            let ch = text[i..].chars().next().unwrap_or(' ');
            out.push(ch);
            i += ch.len_utf8();
        }
    }
    out
}

/// The name of the function a line starts, if it starts one.
fn fn_name(line: &str) -> Option<String> {
    let mut words = line.split_whitespace().peekable();
    while let Some(w) = words.next() {
        let w = w.split('(').next().unwrap_or(w);
        match w {
            "pub" | "const" | "async" | "unsafe" | "default" | "extern" => {}
            _ if w.starts_with("pub(") || w.starts_with('"') => {}
            "fn" => {
                let name: String = words
                    .next()?
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                return (!name.is_empty()).then_some(name);
            }
            _ if w.starts_with("crate)") || w.starts_with("super)") => {}
            _ => return None,
        }
    }
    None
}

/// Where `#[cfg(test)]` modules are, line by line: fed each line (its code, trimmed) before its
/// braces are counted, and each closing brace after.
#[derive(Default)]
struct TestModules {
    /// The brace depth of the test module the lines are in.
    at: Option<i32>,
    /// The line before was `#[cfg(test)]` (or an attribute after it).
    cfg_test: bool,
}

impl TestModules {
    /// Whether the line (at brace `depth` before it) is a test module's: its attribute, its
    /// `mod` line, or a line inside it.
    fn line(&mut self, trimmed: &str, depth: i32) -> bool {
        let mut test = self.at.is_some();
        if trimmed.starts_with("#[cfg(test)]") {
            self.cfg_test = true;
            test = true;
        } else if self.cfg_test && (trimmed.starts_with("mod ") || trimmed.starts_with("pub mod "))
        {
            if trimmed.ends_with('{') && self.at.is_none() {
                self.at = Some(depth);
            }
            self.cfg_test = false;
            test = true;
        } else if !trimmed.is_empty() && !trimmed.starts_with("#[") {
            self.cfg_test = false;
        }
        test
    }

    /// A closing brace brought the depth to `depth`.
    fn closed(&mut self, depth: i32) {
        if self.at == Some(depth) {
            self.at = None;
        }
    }

    /// Inside a test module.
    fn inside(&self) -> bool {
        self.at.is_some()
    }
}

/// Every function with a body in `text` outside `#[cfg(test)]` modules: (name, first line
/// (1-based), lines).
fn function_lengths(text: &str) -> Vec<(String, usize, usize)> {
    let code = code_only(text);
    let mut found = Vec::new();
    // (name, first line, depth at its `fn`, body opened)
    let mut open: Vec<(String, usize, i32, bool)> = Vec::new();
    let mut depth = 0i32;
    // Parentheses and brackets: a `;` inside them (`[f64; 2]`) ends no declaration.
    let mut nest = 0i32;
    let mut tests = TestModules::default();
    for (n, line) in code.lines().enumerate() {
        tests.line(line.trim(), depth);
        if !tests.inside()
            && let Some(name) = fn_name(line)
        {
            open.push((name, n + 1, depth, false));
        }
        for c in line.chars() {
            match c {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    tests.closed(depth);
                    if let Some((_, _, at, true)) = open.last()
                        && *at == depth
                        && let Some((name, first, _, _)) = open.pop()
                    {
                        found.push((name, first, n + 2 - first));
                    }
                }
                '(' | '[' => nest += 1,
                ')' | ']' => nest -= 1,
                ';' => {
                    if let Some((_, _, at, false)) = open.last()
                        && *at == depth
                        && nest == 0
                    {
                        open.pop();
                    }
                }
                _ => {}
            }
            if let Some(last) = open.last_mut()
                && depth > last.2
            {
                last.3 = true;
            }
        }
    }
    found
}

/// The source directory of every crate of the workspace (Cargo.toml's members; the examples are
/// third parties' code, not the project's).
fn crate_source_dirs() -> Vec<String> {
    let manifest = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml"))
        .unwrap_or_else(|e| panic!("Cargo.toml: {e}"));
    let manifest: toml::Table = manifest
        .parse()
        .unwrap_or_else(|e| panic!("Cargo.toml: {e}"));
    let members = manifest["workspace"]["members"]
        .as_array()
        .unwrap_or_else(|| panic!("Cargo.toml: no workspace.members"));
    members
        .iter()
        .filter_map(|m| m.as_str())
        .filter(|m| !m.starts_with("examples/"))
        .map(|m| match m {
            "." => "src".to_string(),
            m => format!("{m}/src"),
        })
        .collect()
}

/// The workspace's source files outside tests (the `tests.rs` files and `tests/` directories
/// are tests).
fn non_test_sources() -> Vec<(String, Vec<String>)> {
    crate_source_dirs()
        .iter()
        .flat_map(|dir| code_files(dir))
        .filter(|(path, _)| !is_test_file(path))
        .collect()
}

/// Whether a source file (its path relative to the workspace) is a test: a `tests.rs` file or
/// one in a `tests/` directory.
fn is_test_file(path: &str) -> bool {
    path.ends_with("/tests.rs") || path.contains("/tests/")
}

#[test]
fn no_function_outside_tests_is_longer_than_80_lines() {
    let mut long = Vec::new();
    for (path, _) in non_test_sources() {
        let text =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/").to_string() + &path)
                .unwrap_or_else(|e| panic!("{path}: {e}"));
        for (name, line, lines) in function_lengths(&text) {
            let allowed = LONG_FUNCTION_ALLOWED.contains(&(path.as_str(), name.as_str()));
            if lines > MAX_FUNCTION_LINES && !allowed {
                long.push(format!("{path}:{line}: fn {name} is {lines} lines"));
            }
        }
    }
    assert!(
        long.is_empty(),
        "functions over {MAX_FUNCTION_LINES} lines (split them by job):\n{}",
        long.join("\n")
    );
}

#[test]
fn the_function_counter_counts_bodies_and_skips_strings_comments_and_tests() {
    let text = r#"
pub fn short(x: u32) -> u32 {
    let s = "}}}"; // }
    let c = '{';
    /* { */
    x + 1
}

trait T {
    fn declared(&self, x: [u8; 2]);
    fn array(x: [u8; 2]) {
    }
    fn provided<'a>(&'a self) -> &'a str {
        r"{"
    }
}

#[cfg(test)]
mod tests {
    fn in_a_test() {
    }
}
"#;
    assert_eq!(
        function_lengths(text),
        [
            ("short".to_string(), 2, 6),
            ("array".to_string(), 11, 2),
            ("provided".to_string(), 13, 3),
        ]
    );
}

/// The largest share of the workspace's non-test lines the app's own `src/` may hold (issue
/// #23): numerics that need none of the app's configuration, command line or transports live
/// in crates of their own, where their rules (above) hold them.
const MAX_APP_SHARE: f64 = 0.40;

/// The lines of `text` outside `#[cfg(test)]` modules (comments and blank lines count: they are
/// the code's to read).
fn non_test_lines(text: &str) -> usize {
    let mut lines = 0;
    let mut depth = 0i32;
    let mut tests = TestModules::default();
    for line in code_only(text).lines() {
        if !tests.line(line.trim(), depth) {
            lines += 1;
        }
        for c in line.chars() {
            match c {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    tests.closed(depth);
                }
                _ => {}
            }
        }
    }
    lines
}

/// Non-test lines per crate source directory, in [`crate_source_dirs`]'s order.
fn lines_per_crate() -> Vec<(String, usize)> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    crate_source_dirs()
        .into_iter()
        .map(|dir| {
            let mut files = Vec::new();
            walk(&root.join(&dir), &mut files);
            let lines = files
                .iter()
                .filter(|f| !is_test_file(&f.strip_prefix(root).unwrap_or(f).display().to_string()))
                .map(|f| {
                    let text = std::fs::read_to_string(f).unwrap_or_else(|e| panic!("{e}"));
                    non_test_lines(&text)
                })
                .sum();
            (dir, lines)
        })
        .collect()
}

#[test]
fn the_app_holds_under_40_percent_of_the_workspace() {
    let per_crate = lines_per_crate();
    let total: usize = per_crate.iter().map(|(_, n)| n).sum();
    let app = per_crate
        .iter()
        .find(|(dir, _)| dir == "src")
        .map_or(0, |(_, n)| *n);
    let share = app as f64 / total as f64;
    let table: Vec<String> = per_crate
        .iter()
        .map(|(dir, n)| format!("{dir}: {n} ({:.1} %)", 100.0 * *n as f64 / total as f64))
        .collect();
    assert!(
        share < MAX_APP_SHARE,
        "src/ holds {:.1} % of the workspace's {total} non-test lines (at most {:.0} %): move \
         what needs none of the app into a crate\n{}",
        100.0 * share,
        100.0 * MAX_APP_SHARE,
        table.join("\n")
    );
}

#[test]
fn the_line_counter_skips_test_modules_and_test_attributes() {
    let text = r#"//! A module.
pub fn f() -> &'static str {
    "}"
}

#[cfg(test)]
mod tests {
    #[test]
    fn t() {
        let _ = '}';
    }
}
pub fn g() {}
#[cfg(test)]
mod other;
"#;
    // The doc line, f (3 lines), the blank line and g.
    assert_eq!(non_test_lines(text), 6);
}

/// Every file of the repository with one of `extensions`, below `dir` (build output, the git
/// directory and fuzz's build output left out).
fn repository_files(
    dir: &std::path::Path,
    extensions: &[&str],
    files: &mut Vec<std::path::PathBuf>,
) {
    for entry in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.unwrap_or_else(|e| panic!("{e}")).path();
        let name = path.file_name().map(|n| n.to_string_lossy().to_string());
        if path.is_dir() {
            if !matches!(
                name.as_deref(),
                Some("target" | ".git" | "corpus" | "artifacts")
            ) {
                repository_files(&path, extensions, files);
            }
        } else if path
            .extension()
            .is_some_and(|e| extensions.iter().any(|x| e == *x))
        {
            files.push(path);
        }
    }
}

/// The comment of `line` in a file with `extension`, if it has one (`//` in Rust, `#` in TOML
/// and shell; a marker inside a string counts too, which errs on the safe side).
fn comment_of<'a>(line: &'a str, extension: &str) -> Option<&'a str> {
    let marker = if extension == "rs" { "//" } else { "#" };
    line.find(marker).map(|i| &line[i..])
}

/// A comment's path must exist in a clone of the repository: the folder of shared notes and
/// references beside the main checkout is not in one (tests/reference/ holds the copies the
/// tests read).
#[test]
fn no_comment_names_a_folder_outside_the_repository() {
    let outside = concat!("..", "/shared");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    repository_files(root, &["rs", "toml", "sh"], &mut files);
    files.sort();
    assert!(files.len() > 100, "only {} files found", files.len());
    let mut found = Vec::new();
    for file in files {
        let extension = file
            .extension()
            .map_or(String::new(), |e| e.to_string_lossy().to_string());
        let Ok(text) = std::fs::read_to_string(&file) else {
            continue;
        };
        for (n, line) in text.lines().enumerate() {
            if comment_of(line, &extension).is_some_and(|c| c.contains(outside)) {
                let rel = file
                    .strip_prefix(root)
                    .unwrap_or(&file)
                    .display()
                    .to_string();
                found.push(format!("{rel}:{}: {}", n + 1, line.trim()));
            }
        }
    }
    assert!(
        found.is_empty(),
        "comments naming {outside} (not in a clone; name the file in the repository):\n{}",
        found.join("\n")
    );
}

#[test]
fn the_comment_check_reads_rust_toml_and_shell_comments() {
    assert_eq!(comment_of("let x = 1; // why", "rs"), Some("// why"));
    assert_eq!(comment_of("key = 1 # why", "toml"), Some("# why"));
    assert_eq!(comment_of("echo hi # why", "sh"), Some("# why"));
    assert_eq!(comment_of("let x = 1;", "rs"), None);
}
