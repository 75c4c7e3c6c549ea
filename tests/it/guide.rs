//! The README and the user guide (docs/, an mdBook: docs/book.toml, docs/src/SUMMARY.md) hold
//! together without mdBook: every relative link and image resolves to a file of the repository,
//! every anchor to a heading of its page (GitHub's anchors), every chapter is reachable from
//! SUMMARY.md, every `lathe-avc SUBCOMMAND` in a code block is a subcommand the binary has, and
//! the README stays a front page.

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// README.md and every Markdown file under docs/ (not docs/book, mdBook's output).
fn markdown_files() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        for entry in entries {
            let path = entry.unwrap_or_else(|e| panic!("{e}")).path();
            if path.is_dir() {
                if path.file_name().is_some_and(|n| n != "book") {
                    walk(&path, out);
                }
            } else if path.extension().is_some_and(|e| e == "md") {
                out.push(path);
            }
        }
    }
    let mut out = vec![repo().join("README.md")];
    walk(&repo().join("docs"), &mut out);
    out.sort();
    out
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A Markdown text's lines, each with its number and whether it is inside a fenced code block
/// (the fence lines themselves count as code).
fn lines(text: &str) -> Vec<(usize, bool, &str)> {
    let mut fence: Option<&str> = None;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        let marker = ["```", "~~~"].into_iter().find(|m| trimmed.starts_with(m));
        match (fence, marker) {
            (None, Some(m)) => {
                fence = Some(m);
                out.push((i + 1, true, line));
            }
            (Some(open), Some(m)) if open == m => {
                fence = None;
                out.push((i + 1, true, line));
            }
            (f, _) => out.push((i + 1, f.is_some(), line)),
        }
    }
    out
}

/// The line with its inline code spans blanked (a link written in backticks is not a link).
fn without_code_spans(line: &str) -> String {
    let mut out = String::with_capacity(line.len());
    let mut in_code = false;
    for c in line.chars() {
        if c == '`' {
            in_code = !in_code;
            out.push(' ');
        } else {
            out.push(if in_code { ' ' } else { c });
        }
    }
    out
}

/// GitHub's anchor of a heading: the text as rendered (code spans, emphasis and link syntax
/// gone), lower case, every character but letters, digits, `-`, `_` and spaces dropped, spaces
/// as `-`.
fn github_anchor(heading: &str) -> String {
    // [text](target) -> text
    let mut text = String::new();
    let mut rest = heading;
    while let Some(open) = rest.find('[') {
        let Some(close) = rest[open..].find("](").map(|c| open + c) else {
            break;
        };
        let Some(end) = rest[close..].find(')').map(|e| close + e) else {
            break;
        };
        text.push_str(&rest[..open]);
        text.push_str(&rest[open + 1..close]);
        rest = &rest[end + 1..];
    }
    text.push_str(rest);
    text.trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || *c == '-' || *c == '_' || *c == ' ')
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// The anchors of a page: one per heading outside code blocks, a repeated one with `-1`, `-2`
/// ... as GitHub numbers them, and every `<a id="...">` / `<a name="...">`.
fn anchors(text: &str) -> BTreeSet<String> {
    let mut seen: HashMap<String, usize> = HashMap::new();
    let mut out = BTreeSet::new();
    for (_, code, line) in lines(text) {
        if code {
            continue;
        }
        for attr in ["<a id=\"", "<a name=\""] {
            let mut rest = line;
            while let Some(i) = rest.find(attr) {
                rest = &rest[i + attr.len()..];
                if let Some(end) = rest.find('"') {
                    out.insert(rest[..end].to_string());
                }
            }
        }
        let hashes = line.chars().take_while(|c| *c == '#').count();
        if !(1..=6).contains(&hashes) || !line[hashes..].starts_with(' ') {
            continue;
        }
        let base = github_anchor(&line[hashes..]);
        let n = seen.entry(base.clone()).or_insert(0);
        out.insert(if *n == 0 {
            base.clone()
        } else {
            format!("{base}-{n}")
        });
        *n += 1;
    }
    out
}

/// The link and image targets of a line outside code: `[text](target)`, `![alt](target)`
/// (a title after the target dropped) and reference definitions `[name]: target`.
fn link_targets(line: &str) -> Vec<String> {
    let line = without_code_spans(line);
    let mut out = Vec::new();
    let mut rest = line.as_str();
    while let Some(i) = rest.find("](") {
        let after = &rest[i + 2..];
        let mut depth = 0usize;
        let mut end = None;
        for (j, c) in after.char_indices() {
            match c {
                '(' => depth += 1,
                ')' if depth == 0 => {
                    end = Some(j);
                    break;
                }
                ')' => depth -= 1,
                _ => {}
            }
        }
        let Some(end) = end else {
            break;
        };
        let target = after[..end].split_whitespace().next().unwrap_or("");
        out.push(target.trim_matches(|c| c == '<' || c == '>').to_string());
        rest = &after[end..];
    }
    let trimmed = line.trim_start();
    if trimmed.starts_with('[')
        && !trimmed.starts_with("[[")
        && let Some((_, target)) = trimmed.split_once("]: ")
    {
        out.push(target.split_whitespace().next().unwrap_or("").to_string());
    }
    out
}

fn is_external(target: &str) -> bool {
    ["http://", "https://", "mailto:", "ftp://"]
        .iter()
        .any(|s| target.starts_with(s))
}

/// Every relative link and anchor of README.md and docs/ resolves: the file (or directory)
/// exists, and an anchor names a heading of the page it points to.
#[test]
fn every_relative_link_and_anchor_of_the_readme_and_the_guide_resolves() {
    let files = markdown_files();
    assert!(files.len() >= 14, "found only {files:?}");
    let mut checked = 0;
    let mut anchored = 0;
    let mut broken = Vec::new();
    for file in &files {
        let text = read(file);
        let dir = file.parent().unwrap_or(Path::new("."));
        let shown = file
            .strip_prefix(repo())
            .unwrap_or(file)
            .display()
            .to_string();
        for (n, code, line) in lines(&text) {
            if code {
                continue;
            }
            for target in link_targets(line) {
                if target.is_empty() {
                    broken.push(format!("{shown}:{n}: an empty link"));
                    continue;
                }
                if is_external(&target) {
                    continue;
                }
                checked += 1;
                let (path, anchor) = target.split_once('#').unwrap_or((&target, ""));
                let resolved = if path.is_empty() {
                    file.clone()
                } else {
                    dir.join(path)
                };
                if !resolved.exists() {
                    broken.push(format!(
                        "{shown}:{n}: `{target}`: no {}",
                        resolved.display()
                    ));
                    continue;
                }
                if anchor.is_empty() {
                    continue;
                }
                anchored += 1;
                if resolved.extension().is_none_or(|e| e != "md") {
                    broken.push(format!(
                        "{shown}:{n}: `{target}`: an anchor into a non-Markdown file"
                    ));
                    continue;
                }
                if !anchors(&read(&resolved)).contains(anchor) {
                    broken.push(format!(
                        "{shown}:{n}: `{target}`: {} has no heading with the anchor #{anchor}",
                        resolved.display()
                    ));
                }
            }
        }
    }
    assert!(
        broken.is_empty(),
        "{} broken links:\n{}",
        broken.len(),
        broken.join("\n")
    );
    // Not vacuous: the README's links into the guide, the chapters' links to each other and
    // into the repository.
    assert!(
        checked >= 60 && anchored >= 5,
        "only {checked} links ({anchored} anchors) checked"
    );
    println!(
        "{checked} relative links checked ({anchored} with an anchor), in {} files",
        files.len()
    );
}

/// Every page of docs/src is a chapter of SUMMARY.md, and every chapter there exists.
#[test]
fn every_chapter_of_the_guide_is_reachable_from_the_summary() {
    let src = repo().join("docs/src");
    let summary = read(&src.join("SUMMARY.md"));
    assert!(
        read(&repo().join("docs/book.toml")).contains("src = \"src\""),
        "docs/book.toml must build docs/src"
    );
    let listed: BTreeSet<PathBuf> = lines(&summary)
        .into_iter()
        .filter(|(_, code, _)| !code)
        .flat_map(|(_, _, l)| link_targets(l))
        .map(|t| src.join(t.split('#').next().unwrap_or("")))
        .collect();
    let pages: Vec<PathBuf> = markdown_files()
        .into_iter()
        .filter(|p| p.starts_with(&src) && p.file_name().is_some_and(|n| n != "SUMMARY.md"))
        .collect();
    assert!(pages.len() >= 12, "{pages:?}");
    for page in &pages {
        assert!(
            listed.contains(page),
            "{} is not a chapter of docs/src/SUMMARY.md",
            page.display()
        );
    }
    for chapter in &listed {
        assert!(
            chapter.is_file(),
            "SUMMARY.md lists {}, which is missing",
            chapter.display()
        );
    }
}

/// The subcommands `lathe-avc --help` lists (`help` included: `lathe-avc help run` exists).
fn subcommands() -> BTreeSet<String> {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .arg("--help")
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let help = String::from_utf8_lossy(&out.stdout);
    let commands: BTreeSet<String> = help
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_string)
        .collect();
    assert!(commands.len() >= 10, "parsed {commands:?} from --help");
    commands
}

/// The words that follow `lathe-avc ` (or `cargo run --release -- `) as a command in a code
/// line: the program's name standing alone (not in a path, a unit name or a user's name
/// before another word of its own kind) and a word that is not a flag.
fn invoked_subcommands(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    for program in ["lathe-avc ", "cargo run --release -- "] {
        let mut from = 0;
        while let Some(i) = line[from..].find(program).map(|i| from + i) {
            from = i + program.len();
            let standalone = line[..i]
                .chars()
                .next_back()
                .is_none_or(|c| c.is_whitespace() || "($`'\"|;&".contains(c));
            if !standalone {
                continue;
            }
            let word: String = line[from..]
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '-' || *c == '_')
                .collect();
            if word.is_empty() || word.starts_with('-') || word.starts_with("lathe-avc") {
                continue;
            }
            if !word.chars().next().is_some_and(|c| c.is_ascii_lowercase()) {
                continue;
            }
            out.push(word);
        }
    }
    out
}

/// Every `lathe-avc SUBCOMMAND` in a code block of README.md and docs/ names a subcommand the
/// binary has.
#[test]
fn every_command_in_a_code_block_of_the_readme_and_the_guide_exists() {
    let commands = subcommands();
    let mut checked = 0;
    let mut unknown = Vec::new();
    for file in markdown_files() {
        let text = read(&file);
        let shown = file
            .strip_prefix(repo())
            .unwrap_or(&file)
            .display()
            .to_string();
        for (n, code, line) in lines(&text) {
            if !code {
                continue;
            }
            for word in invoked_subcommands(line) {
                checked += 1;
                if !commands.contains(&word) {
                    unknown.push(format!("{shown}:{n}: `lathe-avc {word}`: {line}"));
                }
            }
        }
    }
    assert!(
        unknown.is_empty(),
        "commands the binary does not have ({commands:?}):\n{}",
        unknown.join("\n")
    );
    assert!(
        checked >= 30,
        "only {checked} commands found in code blocks"
    );
    println!("{checked} commands in code blocks checked");
}

/// The checker finds what it must: a link, an image, an anchor, a command.
#[test]
fn the_checkers_read_markdown_as_github_does() {
    assert_eq!(
        link_targets("see [`run`](installing.md#run-the-daemon) and ![f](figures/a.png \"t\")"),
        ["installing.md#run-the-daemon", "figures/a.png"]
    );
    assert!(link_targets("`[not](a link)` here").is_empty());
    assert_eq!(github_anchor(" `run`: the daemon"), "run-the-daemon");
    assert_eq!(
        github_anchor(" The conformance kit: `lathe-avc can-conformance`"),
        "the-conformance-kit-lathe-avc-can-conformance"
    );
    assert_eq!(github_anchor(" SYNC (0x080)"), "sync-0x080");
    let page = "# A\n## B\n```\n# not a heading\n```\n## B\n";
    assert_eq!(
        anchors(page),
        ["a", "b", "b-1"].into_iter().map(String::from).collect()
    );
    assert_eq!(
        invoked_subcommands("sudo -u lathe-avc lathe-avc monitor --json | jq ."),
        ["monitor"]
    );
    assert!(invoked_subcommands("systemctl reload lathe-avc").is_empty());
    assert!(invoked_subcommands("cat /etc/lathe-avc/lathe-avc.toml").is_empty());
    assert_eq!(invoked_subcommands("cargo run --release -- run"), ["run"]);
}

/// The README is the front page: at most 250 lines, with a link to every chapter of the guide.
#[test]
fn the_readme_is_a_front_page_into_the_guide() {
    let readme = include_str!("../../README.md");
    let count = readme.lines().count();
    assert!(
        count <= 250,
        "README.md has {count} lines: move what is not the front page into docs/src"
    );
    let summary = include_str!("../../docs/src/SUMMARY.md");
    for target in lines(summary)
        .into_iter()
        .flat_map(|(_, _, l)| link_targets(l))
    {
        assert!(
            readme.contains(&format!("](docs/src/{target})")),
            "README.md does not link to the chapter docs/src/{target}"
        );
    }
}

/// The guide promises API documentation without gaps: every library crate of the workspace
/// warns on a public item without documentation (`cargo doc --workspace --no-deps` is checked
/// by hand: it builds the documentation, too slow for a test).
#[test]
fn every_library_crate_warns_on_missing_docs() {
    for lib in [
        "src/lib.rs",
        "hal/src/lib.rs",
        "control/src/lib.rs",
        "telemetry/src/lib.rs",
        "design/src/lib.rs",
        "gateway/src/lib.rs",
    ] {
        assert!(
            read(&repo().join(lib))
                .lines()
                .any(|l| l.trim() == "#![warn(missing_docs)]"),
            "{lib} lacks #![warn(missing_docs)]"
        );
    }
}
