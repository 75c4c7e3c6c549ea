//! Chatter over a kernel CAN stack, told through the gateway to a client this project did not
//! write (the Python asyncua of examples/opcua-client). The emulator (`can-device
//! --depth-ramp-mm`) cuts a depth ramp from 0.5 to 1.5 times the truth's tangential controlled
//! limit (`lobes --truth`) over 20 s of the plant's time, with regeneration, on the SYNC cycle
//! of configs/lathe-can-sync.toml; the daemon's detector (its `[chatter]`) declares the
//! chatter, and the client's `watch`, subscribed to the gateway in the guest before the cut
//! starts, must see the episode's start event and `Tangential.Chatter.Detected` true. The
//! SYNC/TPDO lockstep makes the physics the in-memory bus's (`tests/it/can_loop.rs`
//! `chatter_over_can_is_declared_past_the_limit`), however slowly the guest runs.

use super::common;
use super::units::{client_with_certificate, with_gateway};
use super::{Scenario, read_json, read_text, shipped_table, table, write};
use lathe_avc::plant::DepthRampMm;
use serde_json::Value;
use std::path::Path;

/// The scenario's name (its files are `chatter-gateway.*`).
pub const NAME: &str = "chatter-gateway";
/// The bus kind of tests/vm/guest.sh that runs on this scenario's configuration.
pub const BUS: &str = "vcan-chatter";
/// The daemon runs until the client saw a chatter start and 2 s more, at most this long (s of
/// the guest's wall time: the chatter, 10.3 s of plant time in, came after 150 s there on
/// 2026-12-24, at 190 cycles a second; this leaves a factor of six for a loaded host).
pub const SECONDS: u32 = 900;
/// The ramp's length in the plant's time, s.
const RAMP_S: f64 = 20.0;
/// The ramp's ends, in units of the limit.
const RAMP_START: f64 = 0.5;
const RAMP_END: f64 = 1.5;
/// The detector may declare the chatter from the limit to this many times it (the in-memory
/// bus: 1.012).
const LATEST: f64 = 1.25;
/// The chatter band of configs/lathe-can-sync.toml, Hz.
const BAND_HZ: std::ops::Range<f64> = 500.0..1100.0;
/// Where the gateway listens in the guest.
const ENDPOINT: &str = "opc.tcp://127.0.0.1:4840";

/// The configuration file of the scenario, in `results`.
fn config_path(results: &Path) -> std::path::PathBuf {
    results.join("chatter.toml")
}

/// [`with_gateway`] on loopback, cutting with the shipped regeneration, no vibration limit
/// (fault 211 would stop the chatter as it grows), the gateway's PKI and state in `results`.
fn config_text(results: &Path) -> String {
    let shipped = table(&shipped_table("lathe-can-sync.toml"), "cutting");
    let mut config = with_gateway(ENDPOINT);
    let mut set = |name: &str, key: &str, value: toml::Value| {
        let mut t = table(&config, name);
        t.insert(key.into(), value);
        config.insert(name.into(), t.into());
    };
    let overlap = shipped
        .get("overlap_factor")
        .cloned()
        .unwrap_or_else(|| panic!("configs/lathe-can-sync.toml has no cutting.overlap_factor"));
    set("cutting", "overlap_factor", overlap);
    set("supervisor", "vibration_limit_m", 0.0.into());
    let pki = results.join("gateway-pki").display().to_string();
    set("gateway", "pki_dir", pki.into());
    let state = results.join("gateway-state").display().to_string();
    set("gateway", "state_dir", state.into());
    toml::to_string(&config).unwrap_or_else(|e| panic!("serializing the chatter config: {e}"))
}

/// The truth's tangential controlled limit at the configured speed, mm, and the ramp through
/// it.
fn ramp(results: &Path) -> (f64, DepthRampMm) {
    let loaded = common::load_text(&config_text(results));
    let speed_rpm = loaded.config.cutting.spindle_speed_rpm;
    let limits = lathe_avc::study::ramp::truth_limits(&loaded, speed_rpm)
        .unwrap_or_else(|e| panic!("the truth's limits: {e}"));
    let limit_mm = limits[1][1].depth_limit_mm;
    let ramp = DepthRampMm {
        start_mm: RAMP_START * limit_mm,
        end_mm: RAMP_END * limit_mm,
        lead_in_s: 0.0,
    };
    (limit_mm, ramp)
}

/// The scenario (tests/vm/guest.sh `chatter_gateway`).
pub fn scenario(results: &Path) -> Scenario {
    let (_, r) = ramp(results);
    Scenario {
        name: NAME,
        kind: super::Kind::ChatterGateway,
        bus: BUS,
        seconds: SECONDS,
        device_args: format!(
            "--depth-ramp-mm {}:{} --ramp-s {RAMP_S}",
            r.start_mm, r.end_mm
        ),
        fault: None,
        latch: super::Latch::After,
        listening: true,
    }
}

/// Writes the configuration and the client's certificate into `results`; the lines of the
/// guest's scenario list that name them.
pub fn stage(results: &Path) -> String {
    let config = config_path(results);
    write(&config, &config_text(results));
    let (python, client) = client_with_certificate(results);
    format!(
        "CHATTER_CONFIG={}\nPYTHON={}\nCLIENT={}\nGATEWAY_URL={ENDPOINT}\n",
        config.display(),
        python.display(),
        client.display()
    )
}

/// The client's notifications (one JSON object a line).
fn notifications(results: &Path) -> Vec<Value> {
    read_text(&results.join(format!("{NAME}.watch.out")))
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// The frequency of a "chatter on the AXIS axis: F Hz, severity S" event message.
fn event_hz(message: &str) -> Option<f64> {
    message
        .split(": ")
        .nth(1)?
        .split(" Hz")
        .next()?
        .parse()
        .ok()
}

/// What the daemon, the gateway and the client must show, beside the common checks of a
/// clean run: the daemon declared one tangential episode from the limit to [`LATEST`] times
/// it, in the band, dropping no sample; the client saw its start event (severity 700, the
/// tangential axis, a frequency in the band) and `Tangential.Chatter.Detected` true.
pub fn check(results: &Path) -> Vec<String> {
    let mut problems = Vec::new();
    let mut expect = |ok: bool, what: String| {
        if !ok {
            problems.push(format!("{NAME}: {what}"));
        }
    };
    let error = read_text(&results.join(format!("{NAME}.error")));
    expect(error.is_empty(), error.trim().to_string());
    let (limit_mm, ramp) = ramp(results);
    let daemon = read_json(&results.join(format!("{NAME}.daemon.json")));
    let device = read_json(&results.join(format!("{NAME}.device.json")));
    expect(
        device["ramp_s"].as_f64() == Some(RAMP_S),
        format!("the emulator cut no ramp: {}", device["depth_ramp_mm"]),
    );
    let chatter = &daemon["chatter"];
    expect(chatter["dropped"] == 0, format!("detector {chatter}"));
    let rate_hz = daemon["loop_rate_hz"].as_f64().unwrap_or(f64::NAN);
    match chatter["episodes"][1].as_array().and_then(|e| e.first()) {
        None => expect(false, format!("no tangential episode: {chatter}")),
        Some(e) => {
            let cycle = e["start_cycle"].as_u64().unwrap_or(0) as f64;
            let depth = ramp.depth_at_mm(cycle / rate_hz, RAMP_S);
            let hz = e["frequency_hz"].as_f64().unwrap_or(f64::NAN);
            eprintln!(
                "{NAME}: declared at cycle {cycle}, {depth:.4} mm = {:.3} x the limit {limit_mm:.4} mm, {hz:.0} Hz, peak severity {}",
                depth / limit_mm,
                e["peak_severity"]
            );
            expect(
                depth >= limit_mm && depth <= LATEST * limit_mm,
                format!("declared at {depth} mm against the limit {limit_mm} mm"),
            );
            expect(BAND_HZ.contains(&hz), format!("episode at {hz} Hz"));
        }
    }
    let seen = notifications(results);
    let start = seen.iter().find(|v| {
        v["event"]
            .as_str()
            .is_some_and(|m| m.starts_with("chatter on the") && !m.contains("ended"))
    });
    match start {
        None => expect(
            false,
            format!(
                "the client saw no chatter start event; watch.err:\n{}",
                read_text(&results.join(format!("{NAME}.watch.err")))
            ),
        ),
        Some(v) => {
            let message = v["event"].as_str().unwrap_or_default();
            eprintln!(
                "{NAME}: the client saw {message:?}, severity {}",
                v["severity"]
            );
            expect(
                v["severity"] == 700,
                format!("event severity {}", v["severity"]),
            );
            expect(
                message.starts_with("chatter on the tangential axis: "),
                format!("the tangential axis chatters first: {message}"),
            );
            let hz = event_hz(message).unwrap_or(f64::NAN);
            expect(BAND_HZ.contains(&hz), format!("event at {hz} Hz"));
        }
    }
    expect(
        seen.iter()
            .any(|v| v["node"] == "Machine.Tangential.Chatter.Detected" && v["value"] == true),
        "the client never saw Tangential.Chatter.Detected true".into(),
    );
    problems
}
