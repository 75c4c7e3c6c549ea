//! `lathe-avc identify --data FILE.csv [--model arx|narx|hw|ss] [orders] [--out MODEL.toml]
//! [--compare-csv FILE] [--plot STEM] [--json]`: runs the pipeline
//! [`crate::pipelines::identify`] and renders its report.

use crate::identify::IdentifyError;
use crate::pipelines::identify::{self as pipeline, report};

pub use crate::pipelines::identify::IdentifyArgs;

/// Runs `lathe-avc identify`; returns what to print.
pub fn run(args: &IdentifyArgs) -> Result<String, IdentifyError> {
    let id = pipeline::run(args)?;
    Ok(if args.json {
        report::json(&id).to_string()
    } else {
        report::text(args, &id)
    })
}
