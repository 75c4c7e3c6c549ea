//! `commission` against simulated machines deliberately unlike their configuration: stiffness
//! x1.15, mass x0.9, a delay of 0.7 tick, probe noise x2, machine modes 4 % higher, on the
//! harsher truth of configs/sim.toml as shipped (the amplifier's 2.5 kHz lag, a 3 kHz tool
//! mode of 0.12 kg at 3 % damping, the actuator's hysteresis 0.1) and on the paper's lathe
//! (none of those). The commissioned values must recover the truth, a single mode must leave
//! the tool mode unexplained (and the fit find it), the design from them must beat the
//! nominal design on that machine, and the safety rules must hold (amplitude checked before
//! anything moves, SocketCAN only with the spindle stopped, a fault aborts with zero force and
//! keeps the partial record). tests/it/commission_closed_loop.rs has the closed-loop run.

use crate::common;

use common::{harsh_text_with, load_text, sim_text_with};
use lathe_avc::commission::{
    CommissionError, CommissionOptions, Commissioning, Passive, commission, output,
};
use lathe_avc::config::{LoadedConfig, load_file};
use lathe_avc::study::{StudyOptions, run_study_on};
use lathe_hal::Axis;
use lathe_hal::sim::{ScheduledFault, SimFault};
use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;

const STIFFNESS_FACTOR: f64 = 1.15;
const MASS_FACTOR: f64 = 0.9;
const TRUTH_DELAY_S: f64 = 70e-6;
const NOISE_FACTOR: f64 = 2.0;
const MODE_SHIFT: f64 = 1.04;
const PASSIVE_S: f64 = 40.0;

/// The mismatch of `[sim]`.
fn mismatch() -> [(&'static str, String); 3] {
    [
        ("stiffness_factor", STIFFNESS_FACTOR.to_string()),
        ("mass_factor", MASS_FACTOR.to_string()),
        ("probe_noise_factor", NOISE_FACTOR.to_string()),
    ]
}

/// `text` as the machine really is: the truth delay, and every `[[axes.*.machine_mode]]`
/// frequency 4 % higher (the controller's resonators stay where the file has them).
fn as_the_machine_is(text: &str) -> String {
    let text = common::with_line(
        text,
        "[sim]",
        &format!("actuation_delay_s = {TRUTH_DELAY_S:e}"),
    );
    shift_machine_modes(&text, MODE_SHIFT)
}

/// configs/sim.toml as shipped (the harsher truth) as the machine really is: the mismatch
/// factors, the delay, the machine modes, and no regeneration (overlap 0: with mu = 1 the
/// passive tool chatters at the configured cut, and the passive record is for the forced
/// vibration the disturbance model describes).
fn truth_text() -> String {
    let [a, b, c] = mismatch();
    let settings = [
        (a.0, a.1.as_str()),
        (b.0, b.1.as_str()),
        (c.0, c.1.as_str()),
        ("overlap_factor", "0.0"),
    ];
    as_the_machine_is(&harsh_text_with(&settings))
}

/// The same machine as the paper's lathe (`common::classic`: no tool mode, no lag, no
/// hysteresis).
fn classic_truth_text() -> String {
    let [a, b, c] = mismatch();
    let settings = [
        (a.0, a.1.as_str()),
        (b.0, b.1.as_str()),
        (c.0, c.1.as_str()),
    ];
    as_the_machine_is(&sim_text_with(&settings))
}

fn shift_machine_modes(text: &str, factor: f64) -> String {
    let mut in_mode = false;
    let mut shifted = 0;
    let out: Vec<String> = text
        .lines()
        .map(|line| {
            let t = line.trim_start();
            if t.starts_with('[') {
                in_mode = t.ends_with(".machine_mode]]");
            }
            let key = line.split('=').next().map(str::trim);
            if in_mode && key == Some("frequency_hz") {
                let value: f64 = line
                    .split('=')
                    .nth(1)
                    .and_then(|v| v.split('#').next())
                    .and_then(|v| v.trim().parse().ok())
                    .unwrap_or_else(|| panic!("machine mode frequency in {line:?}"));
                shifted += 1;
                format!("frequency_hz = {}", value * factor)
            } else {
                line.to_string()
            }
        })
        .collect();
    assert_eq!(
        shifted, 6,
        "three machine modes per axis in configs/sim.toml"
    );
    out.join("\n")
}

/// The machine modes of the truth, per axis, Hz.
fn truth_modes(truth: &LoadedConfig) -> [Vec<f64>; 2] {
    let [(_, r), (_, t)] = truth.config.axes.iter();
    [r, t].map(|a| a.machine_modes.iter().map(|m| m.frequency_hz).collect())
}

struct Commissioned {
    truth: LoadedConfig,
    result: Commissioning,
    dir: PathBuf,
}

/// One commissioning run of `text`'s machine (with a passive record of `passive_s` when
/// given), its output written to a scratch directory named `name`.
fn run(text: &str, passive_s: Option<f64>, name: &str) -> Commissioned {
    let truth = load_text(text);
    let options = CommissionOptions {
        passive: passive_s.map(Passive::Seconds),
        ..CommissionOptions::default()
    };
    let result =
        commission(&truth, &options, &mut |_, _| {}).unwrap_or_else(|e| panic!("commission: {e}"));
    let dir = std::env::temp_dir().join(format!(
        "lathe-avc-commission-{name}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    output::write_all(&dir, &truth, &result, "2026-12-16")
        .unwrap_or_else(|e| panic!("writing the output: {e}"));
    Commissioned { truth, result, dir }
}

/// The mismatched machine on the harsher truth, shared by the tests.
fn commissioned() -> &'static Commissioned {
    static RUN: OnceLock<Commissioned> = OnceLock::new();
    RUN.get_or_init(|| run(&truth_text(), Some(PASSIVE_S), "harsh"))
}

/// The mismatched machine as the paper's lathe.
fn commissioned_classic() -> &'static Commissioned {
    static RUN: OnceLock<Commissioned> = OnceLock::new();
    RUN.get_or_init(|| run(&classic_truth_text(), None, "classic"))
}

fn relative_error(value: f64, truth: f64) -> f64 {
    (value - truth).abs() / truth.abs()
}

/// The truth's m, k and b of an axis as the command sees them: through an actuator that gives
/// g N per commanded N, the tool of m / g, k / g, b / g responds to the command as the truth
/// does. g is the hysteresis' small-signal gain, 1 - `hysteresis_fraction`; at the
/// excitation's forces more of the plays move and the gain is about 0.8 % higher, inside
/// the tolerances below.
fn command_referred(cfg: &lathe_avc::config::AxisConfig) -> (f64, f64, f64, f64) {
    let g = 1.0 - cfg.actuator.hysteresis_fraction;
    (
        cfg.tool.mass_kg * MASS_FACTOR / g,
        cfg.tool.stiffness_n_per_m * STIFFNESS_FACTOR / g,
        cfg.tool.damping_n_s_per_m / g,
        g,
    )
}

/// m, k within 2 %, b within 10 % of `c`'s truth as the command sees it.
fn assert_holder_is_the_truth(c: &Commissioned) {
    let [(_, r), (_, t)] = c.truth.config.axes.iter();
    for (a, cfg) in c.result.axes.iter().zip([r, t]) {
        let (m_true, k_true, b_true, _) = command_referred(cfg);
        let (k, m, b) = (
            a.fit.stiffness_N_per_m.value,
            a.fit.mass_kg.value,
            a.fit.damping_N_s_per_m.value,
        );
        let name = a.axis.name();
        assert!(
            relative_error(k, k_true) < 0.02,
            "{name}: k {k} against {k_true}"
        );
        assert!(
            relative_error(m, m_true) < 0.02,
            "{name}: m {m} against {m_true}"
        );
        assert!(
            relative_error(b, b_true) < 0.10,
            "{name}: b {b} against {b_true}"
        );
    }
}

#[test]
fn the_commissioned_holder_is_the_truth_seen_through_the_actuator() {
    assert_holder_is_the_truth(commissioned());
}

#[test]
fn on_the_papers_lathe_the_commissioned_tool_actuator_is_the_truth() {
    assert_holder_is_the_truth(commissioned_classic());
}

#[test]
fn the_commissioned_delay_and_bandwidth_are_the_truths_within_the_tolerances() {
    let c = commissioned();
    let (delay_s, ci_s) = c.result.delay_s();
    assert!(
        (delay_s - TRUTH_DELAY_S).abs() < 5e-6,
        "delay {delay_s} s +/- {ci_s} against {TRUTH_DELAY_S}"
    );
    let [(_, r), (_, t)] = c.truth.config.axes.iter();
    for (a, cfg) in c.result.axes.iter().zip([r, t]) {
        let truth = cfg
            .actuator
            .bandwidth_hz
            .unwrap_or_else(|| panic!("the harsher truth has a lag"));
        let b = a
            .fit
            .bandwidth_hz()
            .unwrap_or_else(|| panic!("{}: no lag measured", a.axis.name()));
        assert!(
            relative_error(b.value, truth) < 0.05,
            "{}: bandwidth {} +/- {} Hz against {truth}",
            a.axis.name(),
            b.value,
            b.ci95
        );
    }
}

#[test]
fn on_the_papers_lathe_the_fit_finds_the_delay_and_no_lag_and_no_tool_mode() {
    let c = commissioned_classic();
    let (delay_s, ci_s) = c.result.delay_s();
    assert!(
        (delay_s - TRUTH_DELAY_S).abs() < 5e-6,
        "delay {delay_s} s +/- {ci_s} against {TRUTH_DELAY_S}"
    );
    for a in &c.result.axes {
        let name = a.axis.name();
        assert_eq!(
            a.fit.lag_time_constant_s, None,
            "{name}: a lag on a lathe without one"
        );
        assert_eq!(
            a.fit.tool_mode, None,
            "{name}: a tool mode on a lathe without one"
        );
        assert!(
            !a.fit.residual.significant,
            "{name}: a single mode leaves {:?} unexplained",
            a.fit.residual
        );
    }
}

#[test]
fn a_single_mode_leaves_the_tool_mode_unexplained_and_the_fit_finds_it() {
    let c = commissioned();
    let [(_, r), (_, t)] = c.truth.config.axes.iter();
    for (a, cfg) in c.result.axes.iter().zip([r, t]) {
        let name = a.axis.name();
        let truth = &cfg.tool_modes[0];
        let (_, _, _, g) = command_referred(cfg);
        let res = &a.fit.residual;
        // Seen at the holder the tip is an antiresonance at its frequency and a resonance
        // above it (f sqrt(1 + m_tip / m_holder), 1.16 f here).
        assert!(
            res.significant
                && res.peak_db > 6.0
                && res.peak_frequency_hz > truth.frequency_hz
                && res.peak_frequency_hz < 1.3 * truth.frequency_hz,
            "{name}: residual {res:?}"
        );
        let m = a
            .fit
            .tool_mode
            .unwrap_or_else(|| panic!("{name}: no tool mode fitted ({res:?})"));
        assert!(
            relative_error(m.frequency_hz.value, truth.frequency_hz) < 0.02
                && relative_error(m.damping_ratio.value, truth.damping_ratio) < 0.2
                && relative_error(m.mass_kg.value, truth.mass_kg / g) < 0.05,
            "{name}: {m:?} against {truth:?} (the mass through the command, / {g})"
        );
        assert!(
            a.fit.reduced_chi_square < 0.05 * res.reduced_chi_square,
            "{name}: the mode leaves a reduced chi-square of {} of the single mode's {}",
            a.fit.reduced_chi_square,
            res.reduced_chi_square
        );
    }
}

#[test]
fn the_commissioned_noise_floor_is_the_truth_within_the_tolerances() {
    let c = commissioned();
    let [(_, r), (_, t)] = c.truth.config.axes.iter();
    for (a, cfg) in c.result.axes.iter().zip([r, t]) {
        let truth = cfg.probe.noise_floor_m * NOISE_FACTOR;
        let floor = a.noise.floor_m;
        assert!(
            relative_error(floor, truth) < 0.10,
            "{}: noise floor {floor} m against {truth}",
            a.axis.name()
        );
    }
}

#[test]
fn the_commissioned_disturbance_modes_are_the_machine_modes_within_one_percent() {
    let c = commissioned();
    let modes = truth_modes(&c.truth);
    for (a, truth) in c.result.axes.iter().zip(modes.iter()) {
        let fit = a
            .disturbance
            .as_ref()
            .unwrap_or_else(|| panic!("{}: no disturbance fit", a.axis.name()));
        for f_true in truth {
            let nearest = fit
                .modes
                .iter()
                .map(|m| m.frequency_hz)
                .min_by(|x, y| (x - f_true).abs().total_cmp(&(y - f_true).abs()))
                .unwrap_or(f64::NAN);
            assert!(
                relative_error(nearest, *f_true) < 0.01,
                "{}: machine mode {f_true} Hz, nearest fitted {nearest} Hz (all: {:?})",
                a.axis.name(),
                fit.modes.iter().map(|m| m.frequency_hz).collect::<Vec<_>>()
            );
        }
    }
}

#[test]
fn commissioning_both_axes_takes_under_30_s_of_machine_time() {
    let c = commissioned();
    assert!(
        c.result.machine_time_s < 30.0,
        "{} s of machine time",
        c.result.machine_time_s
    );
}

/// The configuration a user writes after commissioning: the nominal file with the fragment
/// included.
fn commissioned_config(dir: &std::path::Path, name: &str) -> LoadedConfig {
    let plant = dir.join("plant.toml");
    let text = format!(
        "include = [{:?}]\n{}",
        plant.display().to_string(),
        include_str!("../../configs/sim.toml")
    );
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap_or_else(|e| panic!("{e}"));
    load_file(&path).unwrap_or_else(|e| panic!("the commissioned configuration: {e}"))
}

#[test]
fn on_the_mismatched_machine_the_commissioned_design_beats_the_nominal_one() {
    let c = commissioned();
    let nominal = common::default_config();
    let measured = commissioned_config(&c.dir, "design-comparison.toml");
    let options = StudyOptions {
        duration_s: 2.0,
        seed: 7,
        cut: None,
    };
    let study = |cfg: &LoadedConfig| {
        run_study_on(cfg, Some(&c.truth), options, &mut |_, _| {})
            .unwrap_or_else(|e| panic!("study: {e}"))
            .summary
    };
    let (a, b) = (study(&nominal), study(&measured));
    for i in 0..2 {
        let (n, m) = (&a.axes[i], &b.axes[i]);
        eprintln!(
            "{}: nominal design {:.1} %, commissioned design {:.1} % on the mismatched machine",
            n.name, n.reduction_percent, m.reduction_percent
        );
        assert!(m.faults.is_empty(), "{}: {:?}", m.name, m.faults);
        assert!(
            m.reduction_percent > n.reduction_percent,
            "{}: commissioned {:.2} % against nominal {:.2} %",
            n.name,
            m.reduction_percent,
            n.reduction_percent
        );
    }
}

#[test]
fn the_commissioned_fragment_names_its_source_and_check_accepts_it() {
    let c = commissioned();
    let plant = std::fs::read_to_string(c.dir.join("plant.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert!(plant.contains("[commissioned]"), "{plant}");
    assert!(plant.contains("2026-12-16"), "{plant}");
    // The lag and the tool mode measured, for the design and its screen.
    for axis in ["radial", "tangential"] {
        for table in [
            format!("[axes.{axis}.actuator]\nbandwidth_hz = "),
            format!("[[axes.{axis}.tool_mode]]"),
        ] {
            assert!(plant.contains(&table), "no {table:?} in\n{plant}");
        }
    }
    for file in [
        "report.json",
        "bode-radial.png",
        "noise-tangential.png",
        "disturbance-radial.png",
    ] {
        let path = c.dir.join(file);
        let len = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        assert!(len > 1000, "{} is missing or empty", path.display());
    }
    commissioned_config(&c.dir, "with-commissioned.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(["check", "--config"])
        .arg(c.dir.join("with-commissioned.toml"))
        .output()
        .unwrap_or_else(|e| panic!("spawn: {e}"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "check: {}{stdout}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("commissioned"),
        "check names the commissioned values' source:\n{stdout}"
    );
}

#[test]
fn an_amplitude_above_the_force_limit_is_refused_before_anything_moves() {
    let cfg = common::default_config();
    let limit = cfg.config.axes.iter()[0].1.actuator.force_limit_n;
    let options = CommissionOptions {
        amplitude_n: Some(1.5 * limit),
        ..CommissionOptions::default()
    };
    let mut cycles = 0;
    let err = commission(&cfg, &options, &mut |done, _| cycles = cycles.max(done))
        .err()
        .unwrap_or_else(|| panic!("an amplitude of 1.5 x the force limit was accepted"));
    assert!(matches!(err, CommissionError::Excitation(_)), "{err}");
    assert_eq!(cycles, 0, "the loop ran {cycles} cycles before the refusal");
}

#[test]
fn on_socketcan_commissioning_needs_the_spindle_stopped() {
    let cfg = common::shipped("lathe-can-sync.toml");
    let err = commission(&cfg, &CommissionOptions::default(), &mut |_, _| {})
        .err()
        .unwrap_or_else(|| panic!("socketcan commissioning ran without --spindle-stopped"));
    assert!(matches!(err, CommissionError::SpindleRunning), "{err}");
    assert!(err.to_string().contains("--spindle-stopped"), "{err}");
}

/// A dropout of `axis` from `fault_cycle` of the commissioning (`options` otherwise) must
/// abort the `run` ("open-loop" or "closed-loop") within 20 cycles of `within` (the cycle
/// counted from that run's start), the record kept: `axis`'s command above `driving_n`
/// before it, every command zero from it on.
pub(crate) fn assert_a_dropout_aborts_with_zero_force(
    options: CommissionOptions,
    (axis, fault_cycle, within): (Axis, u64, u64),
    run: &str,
    driving_n: f64,
) {
    let options = CommissionOptions {
        sim_faults: vec![ScheduledFault::from(fault_cycle, SimFault::Dropout(axis))],
        ..options
    };
    let err = commission(&common::default_config(), &options, &mut |_, _| {})
        .err()
        .unwrap_or_else(|| panic!("a probe dropout did not abort the {run} run"));
    let CommissionError::Aborted {
        run: aborted,
        cycle,
        partial,
        reason,
    } = err
    else {
        panic!("expected an abort, got {err}");
    };
    assert_eq!(aborted, run, "{reason}");
    assert!(
        cycle >= within && cycle < within + 20,
        "fault latched at {cycle} of the {run} run"
    );
    assert!(reason.contains(axis.name()), "{reason}");
    let n = partial.u[0].len() as u64;
    assert!(n > cycle, "{n} cycles recorded, fault at {cycle}");
    assert!(
        partial.u[axis.index()][..cycle as usize]
            .iter()
            .any(|u| u.abs() > driving_n),
        "nothing drove the {} axis before the fault",
        axis.name()
    );
    for (i, u) in partial.u.iter().enumerate() {
        let after = &u[cycle as usize..];
        assert!(
            after.iter().all(|f| *f == 0.0),
            "axis {i}: nonzero command after the fault: {:?}",
            after.iter().find(|f| **f != 0.0)
        );
    }
}

#[test]
fn a_fault_aborts_with_zero_force_and_keeps_the_partial_record() {
    // The radial probe goes stale in the middle of the excitation (after the 2 s quiet
    // record): the supervisor latches a fault.
    assert_a_dropout_aborts_with_zero_force(
        CommissionOptions::default(),
        (Axis::Radial, 30_000, 30_000),
        "open-loop",
        1.0,
    );
}

fn lathe_avc(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(args)
        .env("NO_COLOR", "1")
        .output()
        .unwrap_or_else(|e| panic!("spawn: {e}"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "lathe-avc-commission-cli-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn the_command_aborts_on_a_fault_with_exit_2_and_writes_the_partial_record() {
    let dir = scratch("fault");
    let out = lathe_avc(&[
        "commission",
        "--out",
        dir.to_str().unwrap_or_default(),
        "--sim-fault",
        "dropout:tangential@25000",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("zero force") && stderr.contains("partial-record.csv"),
        "{stderr}"
    );
    let csv = std::fs::read_to_string(dir.join("partial-record.csv")).unwrap_or_default();
    let rows = csv.lines().count();
    assert!(rows > 25_000, "{rows} rows in the partial record");
    assert!(
        !dir.join("plant.toml").exists(),
        "a plant.toml from an aborted run"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_command_refuses_socketcan_without_the_spindle_stopped_and_moves_nothing() {
    let dir = scratch("socketcan");
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/lathe-can-sync.toml");
    let out = lathe_avc(&[
        "commission",
        "--config",
        config,
        "--out",
        dir.to_str().unwrap_or_default(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("--spindle-stopped"), "{stderr}");
    let written = std::fs::read_dir(&dir).map(|d| d.count()).unwrap_or(0);
    assert_eq!(written, 0, "files written by a refused run");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_command_refuses_an_amplitude_above_the_force_limit_naming_the_key() {
    let dir = scratch("amplitude");
    let out = lathe_avc(&[
        "commission",
        "--amplitude-n",
        "1000",
        "--out",
        dir.to_str().unwrap_or_default(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("force limit") && stderr.contains("force_limit_N"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
