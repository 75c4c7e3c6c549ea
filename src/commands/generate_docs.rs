//! `lathe-avc generate-docs --out DIR`: the manual pages (`DIR/man/lathe-avc.1` and one
//! `lathe-avc-SUBCOMMAND.1` per subcommand) and the bash, zsh and fish completions
//! (`DIR/completions/`), all from the clap definition of the command line. The repository keeps
//! them in `docs/` (checked by tests/it/docs.rs) and the Debian package installs them.
//!
//! The output depends only on the code and on Cargo.toml's version: no date, no host, no path.

use std::path::{Path, PathBuf};

/// The generated files: a path relative to `--out`, and its contents.
pub type Files = Vec<(PathBuf, Vec<u8>)>;

/// Why the files could not be made or written.
#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    /// Rendering a page or a script failed.
    #[error("rendering {path}: {source}")]
    Render {
        /// The file being rendered.
        path: PathBuf,
        /// The writer's error.
        source: std::io::Error,
    },
    /// Writing a file (or making its directory) failed.
    #[error("writing {path}: {source}")]
    Write {
        /// The file or directory.
        path: PathBuf,
        /// The file system's error.
        source: std::io::Error,
    },
}

/// The man pages and completions for the command line `cli` (the binary's name is its name).
pub fn files(cli: clap::Command) -> Result<Files, GenerateError> {
    // Without the help subcommand (a page "lathe-avc-help" would say nothing); built, so that
    // each subcommand knows its display name (`lathe-avc-check`), the page's name.
    let mut cli = cli.disable_help_subcommand(true);
    cli.build();
    let mut out = Files::new();
    man_pages(&cli, &mut out)?;
    let name = cli.get_name().to_string();
    use clap_complete::Shell;
    for (shell, file) in [
        (Shell::Bash, format!("{name}.bash")),
        (Shell::Zsh, format!("_{name}")),
        (Shell::Fish, format!("{name}.fish")),
    ] {
        let mut script = Vec::new();
        clap_complete::generate(shell, &mut cli.clone(), &name, &mut script);
        out.push((Path::new("completions").join(file), script));
    }
    Ok(out)
}

/// The page of `cmd` and, depth first, of each of its visible subcommands.
fn man_pages(cmd: &clap::Command, out: &mut Files) -> Result<(), GenerateError> {
    for sub in cmd.get_subcommands().filter(|s| !s.is_hide_set()) {
        man_pages(sub, out)?;
    }
    let man = clap_mangen::Man::new(cmd.clone());
    let path = Path::new("man").join(man.get_filename());
    let mut page = Vec::new();
    man.render(&mut page)
        .map_err(|source| GenerateError::Render {
            path: path.clone(),
            source,
        })?;
    out.push((path, page));
    Ok(())
}

/// Writes [`files`] under `dir` (created when missing); returns what to print: one line per
/// file written.
pub fn run(cli: clap::Command, dir: &Path) -> Result<String, GenerateError> {
    let mut listing = String::new();
    for (relative, contents) in files(cli)? {
        let path = dir.join(&relative);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|source| GenerateError::Write {
                path: parent.to_path_buf(),
                source,
            })?;
        }
        std::fs::write(&path, &contents).map_err(|source| GenerateError::Write {
            path: path.clone(),
            source,
        })?;
        listing += &format!("{}\n", path.display());
    }
    Ok(listing)
}
