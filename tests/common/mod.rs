//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod cargo_graph;
pub mod python;

use lathe_avc::config::{LoadedConfig, embedded_default, load_file};
use lathe_avc::realtime::daemon::{RunOptions, prepare};
use lathe_control::log_ring::spawn_logger;
use lathe_control::{ControlLoop, LoopShared, NoTelemetry, TelemetrySink};
use lathe_hal::Hal;
use lathe_hal::sim::ScheduledFault;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// The embedded default configuration (panics with the error text if it does not load: a test
/// failure, not a user path).
pub fn default_config() -> LoadedConfig {
    embedded_default().unwrap_or_else(|e| panic!("embedded default does not load: {e}"))
}

/// A shipped configuration by file name under configs/.
pub fn shipped(name: &str) -> LoadedConfig {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("configs")
        .join(name);
    load_file(&path).unwrap_or_else(|e| panic!("{name} does not load: {e}"))
}

/// A control loop over the simulated lathe with `faults`, driven by hand (no clock).
pub fn sim_loop(
    config: &LoadedConfig,
    faults: Vec<ScheduledFault>,
) -> ControlLoop<Box<dyn Hal + Send>, NoTelemetry> {
    sim_loop_shared(config, faults).0
}

/// [`sim_loop`], with the state it shares with the non-real-time threads.
pub fn sim_loop_shared(
    config: &LoadedConfig,
    faults: Vec<ScheduledFault>,
) -> (
    ControlLoop<Box<dyn Hal + Send>, NoTelemetry>,
    Arc<LoopShared>,
) {
    let options = RunOptions {
        sim_faults: faults,
        ..RunOptions::default()
    };
    let p = prepare(config, &options).unwrap_or_else(|e| panic!("prepare: {e}"));
    loop_over(p)
}

/// The daemon's control loop over a prepared backend, without telemetry.
pub fn loop_of(p: lathe_avc::realtime::daemon::Prepared) -> CanLoop {
    loop_over(p).0
}

/// The daemon's control loop over a prepared backend, without telemetry, with a logger thread,
/// and the state it shares with the non-real-time threads.
fn loop_over(p: lathe_avc::realtime::daemon::Prepared) -> (CanLoop, Arc<LoopShared>) {
    loop_with(p, NoTelemetry)
}

/// The daemon's control loop over a prepared backend, activated, into `telemetry`, with a
/// logger thread, and the state it shares with the non-real-time threads.
pub fn loop_with<T: TelemetrySink>(
    p: lathe_avc::realtime::daemon::Prepared,
    telemetry: T,
) -> (ControlLoop<Box<dyn Hal + Send>, T>, Arc<LoopShared>) {
    let (log, _thread) = spawn_logger(1024, Arc::new(AtomicBool::new(false)))
        .unwrap_or_else(|e| panic!("logger: {e}"));
    let shared = Arc::new(LoopShared::default());
    let mut control = ControlLoop::new(
        p.hal,
        p.controller,
        p.supervisor,
        telemetry,
        log,
        Arc::clone(&shared),
        p.period_ns,
        64,
    );
    control
        .activate()
        .unwrap_or_else(|e| panic!("activate: {e}"));
    (control, shared)
}

/// configs/sim.toml as the paper's lathe ([`classic`]: the tests of one mechanism each) with
/// every line `key = ...` (in every table) set to `key = value`; panics when a key is not in
/// the file, so a renamed key cannot silently leave a test untouched.
pub fn sim_text_with(settings: &[(&str, &str)]) -> String {
    text_with(&classic(include_str!("../../configs/sim.toml")), settings)
}

/// configs/sim.toml as shipped (the harsher truth: the tool mode, the amplifier's lag, the
/// hysteresis, regeneration) with the settings of [`sim_text_with`].
pub fn harsh_text_with(settings: &[(&str, &str)]) -> String {
    text_with(include_str!("../../configs/sim.toml"), settings)
}

/// `text` with every line `key = ...` set to `key = value` ([`sim_text_with`]).
fn text_with(text: &str, settings: &[(&str, &str)]) -> String {
    let mut text = text.to_string();
    for (key, value) in settings {
        let mut found = false;
        text = text
            .lines()
            .map(|line| {
                if line.split('=').next().map(str::trim) == Some(*key) && line.contains('=') {
                    found = true;
                    format!("{key} = {value}")
                } else {
                    line.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        assert!(found, "`{key}` is not a key of configs/sim.toml");
    }
    text
}

/// `text` without its `[axes.<axis>.disturbance_model]` tables (and their resonators): the
/// controller then models no disturbance.
pub fn without_disturbance_model(text: &str) -> String {
    let mut out = Vec::new();
    let mut skipping = false;
    for line in text.lines() {
        let trimmed = line.trim_start();
        if trimmed.starts_with('[') {
            skipping = trimmed.contains(".disturbance_model");
        }
        if !skipping {
            out.push(line);
        }
    }
    out.join("\n")
}

/// `text` with `line` added right after the table header `table` (e.g. `[controller]`), a
/// line of its own.
pub fn with_line(text: &str, table: &str, line: &str) -> String {
    let header = format!("\n{table}\n");
    assert!(text.contains(&header), "no table {table}");
    text.replacen(&header, &format!("{header}{line}\n"), 1)
}

/// `text` without the table `header` (its header line, comment and all, up to the next table).
pub fn without_table(text: &str, header: &str) -> String {
    let start = text
        .find(&format!("\n{header}"))
        .unwrap_or_else(|| panic!("no table {header}"))
        + 1;
    let end = text[start + 1..]
        .find("\n[")
        .map_or(text.len(), |i| start + i + 2);
    format!("{}{}", &text[..start], &text[end..])
}

/// `text` with the table `header` replaced by `header` and `body` (at the same place).
pub fn with_table(text: &str, header: &str, body: &str) -> String {
    let start = text
        .find(&format!("\n{header}"))
        .unwrap_or_else(|| panic!("no table {header}"))
        + 1;
    let rest = without_table(text, header);
    format!("{}{header}\n{body}\n{}", &rest[..start], &rest[start..])
}

/// Loads configuration text as a file in configs/ would be.
pub fn load_text(text: &str) -> LoadedConfig {
    lathe_avc::config::load_str(text, "variant.toml", std::path::Path::new("configs"))
        .unwrap_or_else(|e| panic!("{e}"))
}

/// [`sim_text_with`], loaded and validated.
pub fn sim_with(settings: &[(&str, &str)]) -> LoadedConfig {
    let text = sim_text_with(settings);
    lathe_avc::config::load_str(&text, "variant.toml", std::path::Path::new("configs"))
        .unwrap_or_else(|e| panic!("{e}"))
}

/// A control loop over a boxed backend without telemetry.
pub type CanLoop = ControlLoop<Box<dyn Hal + Send>, NoTelemetry>;

/// The daemon's control loop over the SocketCAN backend, whose bus is an in-memory
/// [`lathe_hal::can::EmulatedBus`] to the device emulator playing `config`'s plant with `seed`
/// and `faults` (with `record_trace`, the emulator keeps every tick's true displacement).
/// Returns the loop and the emulator, to read its report and trace.
pub fn can_loop(
    config: &LoadedConfig,
    seed: u64,
    faults: lathe_hal::can::DeviceFaults,
    record_trace: bool,
) -> (
    CanLoop,
    Arc<std::sync::Mutex<lathe_hal::can::DeviceEmulator>>,
) {
    can_loop_drifting(config, seed, faults, record_trace, 0.0)
}

/// [`can_loop`] with the emulated probe's clock `drift_ppm` off the loop period (probe-timed
/// cycle).
pub fn can_loop_drifting(
    config: &LoadedConfig,
    seed: u64,
    faults: lathe_hal::can::DeviceFaults,
    record_trace: bool,
    drift_ppm: f64,
) -> (
    CanLoop,
    Arc<std::sync::Mutex<lathe_hal::can::DeviceEmulator>>,
) {
    let spec = lathe_avc::plant::sim_plant_spec(&config.config, seed)
        .unwrap_or_else(|e| panic!("plant: {e}"));
    let (hal, emulator) = can_hal_on(config, spec, faults, record_trace, drift_ppm);
    let p = lathe_avc::realtime::daemon::prepare_with(config, Box::new(hal))
        .unwrap_or_else(|e| panic!("prepare: {e}"));
    (loop_over(p).0, emulator)
}

/// The SocketCAN backend over an in-memory bus to the device emulator cutting the simulated
/// lathe `spec`, the emulated probe's clock `drift_ppm` off the loop period.
pub fn can_hal_on(
    config: &LoadedConfig,
    spec: lathe_hal::sim::SimPlantSpec,
    faults: lathe_hal::can::DeviceFaults,
    record_trace: bool,
    drift_ppm: f64,
) -> (
    lathe_hal::can::SocketCanHal<lathe_hal::can::EmulatedBus>,
    Arc<std::sync::Mutex<lathe_hal::can::DeviceEmulator>>,
) {
    use lathe_hal::can::{BusTiming, CanSession, DeviceEmulator, EmulatedBus, SocketCanHal};
    let can = config.config.can_config();
    let mut device = DeviceEmulator::new(&can, spec, faults, record_trace)
        .unwrap_or_else(|e| panic!("device: {e}"));
    let session = CanSession::new(&can).unwrap_or_else(|e| panic!("session: {e}"));
    let period_ns = (1e9 / config.config.controller.loop_rate_hz).round() as u64;
    device.set_probe_clock(period_ns, drift_ppm);
    let bus = EmulatedBus::new(
        device,
        &can,
        Some(&session.receive_ids()),
        BusTiming::of(&can, period_ns),
    );
    let emulator = bus.device();
    let mut hal = SocketCanHal::with_io(&can, bus).unwrap_or_else(|e| panic!("backend: {e}"));
    hal.set_loop_rate_hz(config.config.controller.loop_rate_hz);
    (hal, emulator)
}

/// The pole moduli of an axis's force model at the loop rate, ascending.
pub fn force_pole_moduli(axis: &lathe_avc::config_design::AxisDesign) -> Vec<f64> {
    let mut moduli: Vec<f64> = axis
        .force
        .ss
        .poles()
        .unwrap_or_default()
        .iter()
        .map(|z| z.norm())
        .collect();
    moduli.sort_by(f64::total_cmp);
    moduli
}

/// The 50-digit reference cases: tests/reference/dare_cases.json, or the project's shared
/// reference when a `shared/reference` folder sits beside the checkout or above it (the file
/// in tests/reference/ is its verbatim copy, and `tests/it/design.rs` checks the two are
/// identical when both exist).
pub fn reference_path() -> std::path::PathBuf {
    let manifest = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest
        .ancestors()
        .skip(1)
        .map(|dir| dir.join("shared/reference/dare_cases.json"))
        .find(|p| p.exists())
        .unwrap_or_else(|| manifest.join("tests/reference/dare_cases.json"))
}

/// [`reference_path`], parsed.
pub fn reference_json() -> serde_json::Value {
    let path = reference_path();
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// configs/sim.toml on the iceoryx2 service `lathe-avc-test/<pid>/<name>`, with the
/// missed-deadline fault off (a loaded, non-real-time test host misses deadlines), written to
/// `dir/sim.toml`; the file and the service name.
pub fn sim_config_on_own_service(
    dir: &std::path::Path,
    name: &str,
) -> (std::path::PathBuf, String) {
    let service = format!("lathe-avc-test/{}/{name}", std::process::id());
    let config = dir.join("sim.toml");
    let text = sim_text_with(&[
        ("missed_deadline_streak", "1000000"),
        ("service_name", &format!("\"{service}\"")),
    ]);
    std::fs::write(&config, text).unwrap_or_else(|e| panic!("{}: {e}", config.display()));
    (config, service)
}

/// `text` (a shipped configuration) as the paper's lathe: one tool mode (eq. 25), an ideal
/// actuator (no bandwidth, no hysteresis), no regeneration (overlap 0), no spindle orders, and
/// no roll-off in the design, for the tests of that physics (the harsher truth has tests of its own).
pub fn classic(text: &str) -> String {
    let mut out = Vec::new();
    let mut skipping = false;
    for line in text.lines() {
        let t = line.trim_start();
        if t.starts_with("[[") || t.starts_with('[') {
            skipping = t.contains(".tool_mode]]") || t.contains(".spindle_order]]");
        }
        let dropped = ["bandwidth_hz", "hysteresis_fraction", "control_rolloff_"]
            .iter()
            .any(|k| t.starts_with(k));
        if skipping || dropped {
            continue;
        }
        if t.starts_with("overlap_factor") {
            out.push("overlap_factor = 0.0".to_string());
        } else {
            out.push(line.to_string());
        }
    }
    out.join("\n")
}

/// The embedded default as the paper's lathe ([`classic`]).
pub fn classic_sim() -> LoadedConfig {
    load_text(&classic(include_str!("../../configs/sim.toml")))
}

/// `config`'s cut without regeneration (overlap 0): the forced vibration the paper's figure
/// measures, not chatter.
pub fn without_regeneration(config: &lathe_avc::config::Config) -> Option<lathe_avc::plant::Cut> {
    Some(lathe_avc::plant::Cut {
        overlap_factor: 0.0,
        ..lathe_avc::plant::Cut::configured(config)
    })
}
