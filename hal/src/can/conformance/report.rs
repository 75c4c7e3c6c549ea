//! The kit's outcome: each check's result, and the report as a table.

use serde::Serialize;

/// How binding a requirement is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Level {
    /// The daemon relies on it: a failure fails the kit.
    #[serde(rename = "MUST")]
    Must,
    /// Recommended: a failure is reported, the kit still passes.
    #[serde(rename = "SHOULD")]
    Should,
}

/// One check's outcome.
#[derive(Debug, Clone, Serialize)]
pub struct CheckResult {
    /// Short identifier, e.g. `tpdo.counter`.
    pub id: &'static str,
    /// MUST or SHOULD.
    pub level: Level,
    /// The requirement, in words.
    pub requirement: &'static str,
    /// Whether the device met it.
    pub pass: bool,
    /// What was measured.
    pub detail: String,
}

/// The kit's report.
#[derive(Debug, Clone, Serialize)]
pub struct ConformanceReport {
    /// Interface tested on.
    pub interface: String,
    /// Configuration source.
    pub config: String,
    /// Every check, in the order run.
    pub checks: Vec<CheckResult>,
    /// No MUST failed.
    pub pass: bool,
}

/// Collects the checks.
pub(super) struct Checks(pub(super) Vec<CheckResult>);

impl Checks {
    pub(super) fn add(
        &mut self,
        id: &'static str,
        level: Level,
        requirement: &'static str,
        pass: bool,
        detail: String,
    ) {
        self.0.push(CheckResult {
            id,
            level,
            requirement,
            pass,
            detail,
        });
    }
}

/// The report as a text table.
pub fn table(report: &ConformanceReport) -> String {
    use std::fmt::Write as _;
    let mut out = format!(
        "CAN device conformance on {} ({})\n\n| result | level | check | requirement | measured |\n| --- | --- | --- | --- | --- |\n",
        report.interface, report.config
    );
    for c in &report.checks {
        let result = match (c.pass, c.level) {
            (true, _) => "pass",
            (false, Level::Must) => "FAIL",
            (false, Level::Should) => "warn",
        };
        let level = match c.level {
            Level::Must => "MUST",
            Level::Should => "SHOULD",
        };
        let _ = writeln!(
            out,
            "| {result} | {level} | {} | {} | {} |",
            c.id, c.requirement, c.detail
        );
    }
    let failed = report
        .checks
        .iter()
        .filter(|c| !c.pass && c.level == Level::Must)
        .count();
    let _ = writeln!(
        out,
        "\n{} checks, {} MUST failed: {}",
        report.checks.len(),
        failed,
        if report.pass {
            "CONFORMS"
        } else {
            "DOES NOT CONFORM"
        }
    );
    out
}
