//! What the loader reads besides the TOML: the calibration summary of a measured delay, the
//! force-model files, and any file with a bound on its size.

use super::*;

/// `controller.actuation_delay_s = "measured"`: reads the p99 of `sample_to_command_us` from
/// the calibration run's summary named by `calibration_summary_file` (resolved already, see
/// [`super::paths`]); the file read goes onto `read`.
pub(super) fn resolve_calibration(
    config: &mut Config,
    text: &str,
    source_name: &str,
    read: &mut Vec<ReadFile>,
) -> Result<(), ConfigError> {
    let measured = Some(DelaySetting::Keyword(DelayKeyword::Measured));
    if config.controller.actuation_delay_s != measured {
        return Ok(());
    }
    // A missing file key is reported by validation, with the other problems.
    let Some(path) = config.controller.calibration_summary_file.clone() else {
        return Ok(());
    };
    let key = "controller.calibration_summary_file";
    let fail = |message: String| {
        ConfigError::single(
            source_name,
            Problem {
                location: locate_key(text, key),
                key: key.to_string(),
                message,
            },
        )
    };
    let summary = read_bounded(&path).map_err(|why| {
        fail(format!(
            "cannot read the calibration summary {}: {why}",
            path.display()
        ))
    })?;
    let json: serde_json::Value = serde_json::from_str(&summary).map_err(|e| {
        fail(format!(
            "the calibration summary {} is not JSON: {e}",
            path.display()
        ))
    })?;
    let p99_us = json["sample_to_command_us"]["p99"].as_f64().ok_or_else(|| {
        fail(format!(
            "the calibration summary {} has no sample_to_command_us.p99: write it with `lathe-avc run --summary FILE` on this bus",
            path.display()
        ))
    })?;
    let count = json["sample_to_command_us"]["count"].as_u64().unwrap_or(0);
    if !(p99_us.is_finite() && p99_us > 0.0) || count == 0 {
        return Err(fail(format!(
            "the calibration summary {} has sample_to_command_us.p99 = {p99_us} us over {count} cycles: expected a measured delay > 0",
            path.display()
        )));
    }
    config.controller.measured_sample_to_command =
        Some((p99_us * 1e-6, format!("{}, {count} cycles", path.display())));
    read.push(ReadFile {
        role: "calibration_summary_file".into(),
        name: path.display().to_string(),
        text: summary,
    });
    Ok(())
}

/// Reads each axis's `force_model_file` (resolved already, see [`super::paths`]) into its
/// `force_model`; the files read go onto `read`.
pub(super) fn resolve_force_model_files(
    config: &mut Config,
    text: &str,
    source_name: &str,
    read: &mut Vec<ReadFile>,
) -> Result<(), ConfigError> {
    for (name, axis) in [
        ("radial", &mut config.axes.radial),
        ("tangential", &mut config.axes.tangential),
    ] {
        let key = format!("axes.{name}");
        match (&axis.force_model, &axis.force_model_file) {
            (Some(_), Some(_)) => {
                return Err(ConfigError::single(
                    source_name,
                    Problem {
                        location: locate_key(text, &format!("{key}.force_model_file")),
                        key: format!("{key}.force_model_file"),
                        message: "give either [force_model] or force_model_file, not both".into(),
                    },
                ));
            }
            (None, None) => {
                return Err(ConfigError::single(source_name, Problem {
                    location: locate_key(text, &key),
                    key: format!("{key}.force_model"),
                    message: "missing: a [force_model] table or a force_model_file (the cutting-force model, eq. 23)".into(),
                }));
            }
            (None, Some(file)) => {
                let path: PathBuf = file.clone();
                let file_key = format!("{key}.force_model_file");
                let pointer = || Problem {
                    location: locate_key(text, &file_key),
                    key: file_key.clone(),
                    message: String::new(),
                };
                let model_text = read_bounded(&path).map_err(|why| {
                    let mut p = pointer();
                    p.message =
                        format!("cannot read the force-model file {}: {why}", path.display());
                    ConfigError::single(source_name, p)
                })?;
                let model = parse_toml(&model_text, &path.display().to_string()).map_err(
                    |mut e: ConfigError| {
                        // Name the line that pointed at the file, too.
                        let p = pointer();
                        let at = match p.location {
                            Some((line, col)) => format!("{source_name}:{line}:{col}"),
                            None => source_name.to_string(),
                        };
                        for problem in &mut e.problems {
                            problem.message = format!(
                                "{} (in the force-model file named by `{}` at {at})",
                                problem.message, p.key
                            );
                        }
                        e
                    },
                )?;
                axis.force_model = Some(model);
                read.push(ReadFile {
                    role: format!("force_model_file ({name})"),
                    name: path.display().to_string(),
                    text: model_text,
                });
            }
            (Some(_), None) => {}
        }
    }
    Ok(())
}

/// The largest file the loader reads (a configuration or a force-model file), bytes. The
/// shipped configurations are about 12 KiB and a force model of the largest order (9 states)
/// under 2 KiB; 1 MiB leaves room for any comments while a device file such as /dev/zero, or a
/// wrong path to a large data file, is refused instead of read until memory runs out.
pub const MAX_CONFIG_FILE_BYTES: u64 = 1 << 20;

/// Reads `path` as text; the error names the file and says which file it was meant to be.
pub(super) fn read_text(path: &Path, what: &str) -> Result<String, ConfigError> {
    read_bounded(path).map_err(|why| {
        let problem = Problem {
            key: String::new(),
            location: None,
            message: format!("cannot read {what}: {why}"),
        };
        ConfigError::single(&path.display().to_string(), problem)
    })
}

/// Reads a regular file of at most [`MAX_CONFIG_FILE_BYTES`] as UTF-8 text. Anything else (a
/// directory, a device, a FIFO, a socket) is refused without reading from it: it is opened
/// non-blocking (a FIFO without a writer would block the open) and checked with fstat.
pub(super) fn read_bounded(path: &Path) -> Result<String, String> {
    use std::io::Read;
    use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| e.to_string())?;
    let meta = file.metadata().map_err(|e| e.to_string())?;
    let kind = meta.file_type();
    if !kind.is_file() {
        let what = if kind.is_dir() {
            "a directory"
        } else if kind.is_char_device() {
            "a character device"
        } else if kind.is_block_device() {
            "a block device"
        } else if kind.is_fifo() {
            "a FIFO"
        } else if kind.is_socket() {
            "a socket"
        } else {
            "something other than a file"
        };
        return Err(format!("it is {what}, not a regular file"));
    }
    let too_big = || {
        format!(
            "larger than the {} KiB limit for configuration files",
            MAX_CONFIG_FILE_BYTES / 1024
        )
    };
    if meta.len() > MAX_CONFIG_FILE_BYTES {
        return Err(too_big());
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    // One byte more than the limit tells a file that grew since the fstat.
    file.take(MAX_CONFIG_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| e.to_string())?;
    if bytes.len() as u64 > MAX_CONFIG_FILE_BYTES {
        return Err(too_big());
    }
    String::from_utf8(bytes).map_err(|e| format!("not UTF-8 text: {e}"))
}
