//! Telemetry building blocks without shared memory: sample layout, producer ring, gap
//! accounting, records, clock, names.

use iceoryx2::prelude::ZeroCopySend;
use lathe_control::clock::{NS_PER_S, monotonic_ns, realtime_ns, sleep_until_ns};
use lathe_telemetry::record::{csv_header, csv_row, json_line};
use lathe_telemetry::sample::state_name;
use lathe_telemetry::service::service_names;
use lathe_telemetry::*;

fn config(decimation: u32, ring_capacity: u32) -> RingConfig {
    RingConfig {
        decimation,
        ring_capacity,
    }
}

fn sample(run_id: u64, sequence: u64, dropped_samples: u64) -> TelemetrySample {
    TelemetrySample {
        run_id,
        sequence,
        dropped_samples,
        ..TelemetrySample::default()
    }
}

#[test]
fn sample_layout_has_no_padding() {
    let axis_fields = 8 + 8 * TELEMETRY_MAX_STATES + 4 + 4 + 6 * 8 + 3 * 8;
    assert_eq!(std::mem::size_of::<AxisTelemetry>(), axis_fields);
    let sample_fields = 5 * 8 + 4 + 4 + 8 + 8 + 4 + 4 + 8 + 4 + 4 + 8;
    assert_eq!(
        std::mem::size_of::<TelemetrySample>(),
        sample_fields + TELEMETRY_AXES * axis_fields
    );
}

#[test]
fn iceoryx2_type_name_is_the_versioned_constant() {
    // SAFETY: type_name has no preconditions; the derive returns the attribute's string.
    let name = unsafe { <TelemetrySample as ZeroCopySend>::type_name() };
    assert_eq!(name, TELEMETRY_TYPE_NAME);
    assert!(name.ends_with(&format!("_v{TELEMETRY_SAMPLE_VERSION}")));
}

#[test]
fn controller_states_round_trip_and_unknown_values_are_shown() {
    for v in 0..5 {
        assert_eq!(ControllerState::from_u32(v).map(|s| s as u32), Some(v));
    }
    assert_eq!(state_name(2), "running");
    assert_eq!(state_name(9), "unknown(9)");
}

#[test]
fn sequence_counts_offers_and_drops_travel_in_later_samples() {
    let (mut tx, mut rx) = telemetry_channel(&config(1, 2)).expect("channel");
    let s = TelemetrySample::default();
    assert_eq!(tx.push(&s), PushOutcome::Queued);
    assert_eq!(tx.push(&s), PushOutcome::Queued);
    assert_eq!(tx.push(&s), PushOutcome::Dropped);
    assert_eq!(rx.pop().map(|s| s.sequence), Some(0));
    assert_eq!(rx.pop().map(|s| s.sequence), Some(1));
    assert_eq!(tx.push(&s), PushOutcome::Queued);
    let last = rx.pop().expect("a sample");
    assert_eq!((last.sequence, last.dropped_samples), (3, 1));
    assert_eq!((rx.dropped(), rx.offered(), tx.dropped()), (1, 4, 1));
    assert_eq!(last.version, TELEMETRY_SAMPLE_VERSION);
    assert_eq!(last.run_id, tx.run_id());
}

#[test]
fn decimation_queues_one_cycle_in_n_without_sequence_gaps() {
    let (mut tx, mut rx) = telemetry_channel(&config(3, 64)).expect("channel");
    let mut s = TelemetrySample::default();
    for cycle in 0..9 {
        s.cycle = cycle;
        tx.push(&s);
    }
    let got: Vec<(u64, u64, u32)> = std::iter::from_fn(|| rx.pop())
        .map(|s| (s.sequence, s.cycle, s.decimation))
        .collect();
    assert_eq!(got, vec![(0, 0, 3), (1, 3, 3), (2, 6, 3)]);
}

#[test]
fn state_changes_are_counted_once_per_change() {
    let (tx, rx) = telemetry_channel(&config(1, 16)).expect("channel");
    tx.notify_state(2, 0);
    tx.notify_state(2, 0);
    tx.notify_state(3, 17);
    let r = rx.state_report();
    assert_eq!((r.changes, r.state, r.fault_code), (2, 3, 17));
}

#[test]
fn zero_decimation_or_capacity_is_an_error_value() {
    assert!(matches!(
        telemetry_channel(&config(0, 16)),
        Err(TelemetryError::Config { .. })
    ));
    assert!(telemetry_channel(&config(1, 0)).is_err());
}

#[test]
fn dropping_the_producer_is_seen_by_the_consumer() {
    let (tx, rx) = telemetry_channel(&config(1, 16)).expect("channel");
    assert!(!rx.producer_gone());
    drop(tx);
    assert!(rx.producer_gone());
}

#[test]
fn gaps_are_counted_with_their_ranges_and_ring_drops() {
    let mut g = GapTracker::new();
    assert_eq!(g.observe(&sample(1, 0, 0)), Observation::First);
    assert_eq!(g.observe(&sample(1, 1, 0)), Observation::InOrder);
    let gap = GapRange {
        run_id: 1,
        first: 2,
        last: 4,
    };
    assert_eq!(g.observe(&sample(1, 5, 3)), Observation::Gap(gap));
    assert_eq!(
        (g.received, g.gaps, g.missing, g.ring_drops()),
        (3, 1, 3, 3)
    );
    assert_eq!(g.ranges, vec![gap]);
    assert!(g.report().contains("sequence 2..=4 (3 samples)"));
}

#[test]
fn a_new_run_is_a_restart_not_a_gap() {
    let mut g = GapTracker::new();
    g.observe(&sample(1, 10, 0));
    g.observe(&sample(1, 11, 0));
    assert_eq!(
        g.observe(&sample(2, 0, 0)),
        Observation::Restart { previous_run_id: 1 }
    );
    assert_eq!(g.observe(&sample(2, 1, 0)), Observation::InOrder);
    assert_eq!((g.gaps, g.missing, g.restarts), (0, 0, 1));
    assert_eq!(g.run_id(), Some(2));
    assert_eq!(g.last_sequence(), Some(1));
}

#[test]
fn a_sequence_that_goes_back_in_the_same_run_is_a_restart_and_a_repeat_a_duplicate() {
    let mut g = GapTracker::new();
    g.observe(&sample(1, 100, 0));
    g.observe(&sample(1, 101, 0));
    assert_eq!(g.observe(&sample(1, 101, 0)), Observation::Duplicate);
    assert!(matches!(
        g.observe(&sample(1, 3, 0)),
        Observation::Restart { .. }
    ));
    assert_eq!((g.duplicates, g.restarts, g.gaps), (1, 1, 0));
}

#[test]
fn csv_rows_have_as_many_columns_as_the_header_and_units_in_names() {
    let header = csv_header();
    let row = csv_row(&TelemetrySample::default());
    assert_eq!(header.split(',').count(), row.split(',').count());
    for col in [
        "timestamp_ns",
        "radial_measured_m",
        "tangential_force_applied_N",
        "radial_state_1_v_m_per_s",
        "tangential_state_11",
    ] {
        assert!(header.split(',').any(|c| c == col), "missing column {col}");
    }
}

#[test]
fn json_lines_are_objects_and_nan_is_null() {
    let mut s = TelemetrySample::default();
    s.axes[0].measured_m = f64::NAN;
    s.sequence = 42;
    let v: serde_json::Value = serde_json::from_str(&json_line(&s)).expect("valid JSON");
    assert_eq!(v["sequence"], 42);
    assert!(v["axes"][0]["measured_m"].is_null());
    assert_eq!(v["axes"][1]["states"].as_array().map(|a| a.len()), Some(12));
    // Units spelled as in the CSV header and the configuration: `_N`.
    for key in [
        "force_lqg_N",
        "force_p_N",
        "force_applied_N",
        "force_limit_N",
    ] {
        assert!(v["axes"][0][key].is_number(), "{key} missing in {v}");
    }
    assert!(v["axes"][0]["force_lqg_n"].is_null());
}

/// The monitor's CSV and the study's traces name the same quantity the same way, with the unit
/// spelled as in the configuration keys (`_N`, never `_n`).
#[test]
fn monitor_csv_and_study_traces_spell_quantities_and_units_alike() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lathe-avc"))
        .args(["simulate", "--duration-s", "0.05", "--out"])
        .arg(dir.path())
        .output()
        .expect("run simulate");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let traces = std::fs::read_to_string(dir.path().join("traces-radial.csv")).expect("traces");
    let trace_columns: Vec<&str> = traces.lines().next().unwrap_or("").split(',').collect();
    let header = csv_header();
    let monitor_columns: Vec<&str> = header
        .split(',')
        .map(|c| c.strip_prefix("radial_").unwrap_or(c))
        .collect();
    let mut shared = 0;
    for t in &trace_columns {
        if let Some(m) = monitor_columns.iter().find(|m| m.eq_ignore_ascii_case(t)) {
            assert_eq!(m, t, "the monitor and the traces spell `{t}` differently");
            shared += 1;
        }
    }
    assert!(
        shared >= 4,
        "only {shared} shared columns: {trace_columns:?}"
    );
    for c in header.split(',').chain(trace_columns.iter().copied()) {
        assert!(
            !c.ends_with("_n"),
            "column {c}: force unit spelled `_n`, not `_N`"
        );
    }
}

#[test]
fn monotonic_sleep_reaches_its_absolute_deadline() {
    let t0 = monotonic_ns();
    assert!(t0 > 0);
    let deadline = t0 + 2_000_000;
    sleep_until_ns(deadline);
    assert!(monotonic_ns() >= deadline);
    sleep_until_ns(1); // in the past: returns at once
    assert!(realtime_ns() > 1_600_000_000 * NS_PER_S);
}

#[test]
fn event_service_is_named_after_the_telemetry_service() {
    let (data, events) = service_names("lathe-avc/telemetry").expect("valid names");
    assert_eq!(data.as_str(), "lathe-avc/telemetry");
    assert_eq!(events.as_str(), "lathe-avc/telemetry/events");
    assert!(matches!(
        service_names(""),
        Err(TelemetryError::ServiceName { .. })
    ));
}
