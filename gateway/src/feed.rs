//! What the gateway makes of the telemetry stream, without iceoryx2 or OPC UA: the windows, the
//! online/offline decision, the state-change events and the passive baseline. The feed thread
//! (`telemetry.rs`) hands it every sample and calls [`Feed::tick`]; each tick at the update
//! period yields one [`Snapshot`] for the OPC UA side (decimation: one per period, whatever the
//! sample rate).

use crate::baseline::{AxisBaseline, Baseline, save_baseline};
use crate::window::{Aggregator, reduction_percent};
use lathe_control::fault_code_reason;
use lathe_telemetry::TelemetrySample;
use lathe_telemetry::sample::{AxisTelemetry, FLAG_CHATTER, TELEMETRY_AXES, state_name};
use std::path::PathBuf;

/// Settings of a [`Feed`].
#[derive(Debug, Clone, PartialEq)]
pub struct FeedSettings {
    /// Update period of the OPC UA values (one bin), ns.
    pub update_period_ns: u64,
    /// Bins of the short window (1 s at 100 ms).
    pub short_bins: usize,
    /// Bins of the long window (10 s at 100 ms).
    pub long_bins: usize,
    /// No sample for this long: offline, ns.
    pub offline_timeout_ns: u64,
    /// Where the baseline is kept (`None`: in memory only).
    pub baseline_path: Option<PathBuf>,
}

/// An event for the Machine object.
#[derive(Debug, Clone, PartialEq)]
pub struct MachineEvent {
    /// `"running -> faulted: <reason> (code N)"` and the like.
    pub message: String,
    /// OPC UA severity, 1-1000.
    pub severity: u16,
    /// When, CLOCK_MONOTONIC ns (the sample's time; the gateway's own for offline).
    pub monotonic_ns: u64,
}

/// Status of a windowed figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quality {
    /// A full window of data.
    Good,
    /// Less than a full window (just started, or just back online).
    Uncertain,
    /// No data (no baseline, no readings).
    NoData,
    /// The daemon is offline.
    NoCommunication,
}

/// A value and its quality.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Figure {
    /// The value (NaN when there is none).
    pub value: f64,
    /// Its quality.
    pub quality: Quality,
}

impl Figure {
    fn of(value: Option<f64>, full: bool, online: bool) -> Self {
        match (online, value) {
            (false, v) => Self {
                value: v.unwrap_or(f64::NAN),
                quality: Quality::NoCommunication,
            },
            (true, None) => Self {
                value: f64::NAN,
                quality: Quality::NoData,
            },
            (true, Some(v)) => Self {
                value: v,
                quality: if full {
                    Quality::Good
                } else {
                    Quality::Uncertain
                },
            },
        }
    }
}

/// One axis' figures in a snapshot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisFigures {
    /// Dynamic displacement RMS over 1 s, m.
    pub displacement_rms_1s_m: Figure,
    /// Dynamic displacement RMS over 10 s, m.
    pub displacement_rms_10s_m: Figure,
    /// Reduction of the 10 s RMS against the last passive baseline, percent.
    pub vibration_reduction_percent: Figure,
    /// Control force RMS over 10 s, N.
    pub control_force_rms_n: Figure,
    /// Control force peak over 10 s, N.
    pub control_force_peak_n: Figure,
    /// Saturated share over 10 s, percent.
    pub saturated_percent: Figure,
}

/// One axis' chatter detector, as the newest sample carries it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ChatterFigures {
    /// The detector declares chatter ([`FLAG_CHATTER`]).
    pub detected: bool,
    /// The detector's dominant frequency near the tool's modes (the chatter frequency while
    /// detected), Hz; 0 before its first verdict.
    pub frequency_hz: f64,
    /// Its severity (RMS of the non-periodic part over the quiet cut's).
    pub severity: f64,
}

impl ChatterFigures {
    fn of(a: &AxisTelemetry) -> Self {
        Self {
            detected: a.flags & FLAG_CHATTER != 0,
            frequency_hz: a.chatter_frequency_hz,
            severity: a.chatter_severity,
        }
    }
}

/// The axes' names in events, indexed like the telemetry's axes.
const AXIS_NAMES: [&str; TELEMETRY_AXES] = ["radial", "tangential"];
/// OPC UA severity of a chatter episode's start and end events.
pub const CHATTER_EVENT_SEVERITY: u16 = 700;

/// What the OPC UA side shows after one update period.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// A sample came within the offline timeout.
    pub online: bool,
    /// The state's name, or "offline".
    pub state: String,
    /// The wire state (0 idle ... 4 stopped; the last known when offline).
    pub state_code: u32,
    /// Fault code (0 none).
    pub fault_code: u32,
    /// Its reason.
    pub fault_reason: &'static str,
    /// Time of the newest sample, CLOCK_MONOTONIC ns (0 before the first).
    pub source_monotonic_ns: u64,
    /// Control cycles of the run.
    pub cycles: u64,
    /// Missed deadlines of the run.
    pub missed_deadlines: u64,
    /// Wake latency p99 over 10 s, us.
    pub wake_latency_p99_us: Figure,
    /// Radial, tangential.
    pub axes: [AxisFigures; TELEMETRY_AXES],
    /// Radial, tangential: the chatter detector in the newest sample.
    pub chatter: [ChatterFigures; TELEMETRY_AXES],
    /// The spindle speed the daemon was told, rev/min, in the newest sample.
    pub spindle_speed_rpm: f64,
    /// Events since the previous snapshot.
    pub events: Vec<MachineEvent>,
}

/// The gateway's view of the stream.
#[derive(Debug)]
pub struct Feed {
    settings: FeedSettings,
    agg: Aggregator,
    last: Option<TelemetrySample>,
    last_rx_ns: Option<u64>,
    online: bool,
    next_tick_ns: Option<u64>,
    baseline: Baseline,
    events: Vec<MachineEvent>,
    /// Errors writing the baseline (logged by the caller once).
    pub baseline_errors: Vec<String>,
}

fn severity(state: &str) -> u16 {
    match state {
        "faulted" => 800,
        "offline" => 700,
        "stopped" => 500,
        _ => 300,
    }
}

impl Feed {
    /// A feed starting offline with `baseline` (loaded from the state file).
    pub fn new(settings: FeedSettings, baseline: Baseline) -> Self {
        let agg = Aggregator::new(settings.short_bins, settings.long_bins);
        Self {
            settings,
            agg,
            last: None,
            last_rx_ns: None,
            online: false,
            next_tick_ns: None,
            baseline,
            events: Vec::new(),
            baseline_errors: Vec::new(),
        }
    }

    /// The baseline in force.
    pub fn baseline(&self) -> Baseline {
        self.baseline
    }

    /// True while online.
    pub fn online(&self) -> bool {
        self.online
    }

    /// A sample arrived at the gateway's time `now_ns`.
    pub fn on_sample(&mut self, s: &TelemetrySample, now_ns: u64) {
        self.last_rx_ns = Some(now_ns);
        let previous = self.last;
        if !self.online {
            self.online = true;
            self.agg.clear();
            let from = if previous.is_some() {
                "offline"
            } else {
                "started"
            };
            self.event(
                format!(
                    "{from} -> {}: telemetry online (run {})",
                    state_name(s.state),
                    s.run_id
                ),
                300,
                s.timestamp_ns,
            );
        } else if previous.is_some_and(|p| p.run_id != s.run_id) {
            self.agg.clear();
            self.event(
                format!("new daemon run {} ({})", s.run_id, state_name(s.state)),
                300,
                s.timestamp_ns,
            );
        }
        if let Some(p) = previous
            && self.online
            && p.run_id == s.run_id
            && (p.state != s.state || p.fault_code != s.fault_code)
        {
            let to = state_name(s.state);
            let message = if s.fault_code != 0 {
                format!(
                    "{} -> {to}: {} (code {})",
                    state_name(p.state),
                    fault_code_reason(s.fault_code),
                    s.fault_code
                )
            } else {
                format!("{} -> {to}", state_name(p.state))
            };
            self.event(message, severity(&to), s.timestamp_ns);
        }
        if let Some(p) = previous
            && p.run_id == s.run_id
        {
            self.chatter_events(&p, s);
        }
        self.agg.add(s);
        self.last = Some(*s);
    }

    /// An event at each chatter episode's start and end ([`FLAG_CHATTER`] set and cleared
    /// between two samples of a run).
    fn chatter_events(&mut self, previous: &TelemetrySample, s: &TelemetrySample) {
        for (i, name) in AXIS_NAMES.iter().enumerate() {
            let (was, now) = (
                ChatterFigures::of(&previous.axes[i]),
                ChatterFigures::of(&s.axes[i]),
            );
            match (was.detected, now.detected) {
                (false, true) => {
                    let since = s.axes[i].chatter_since_ns;
                    self.event(
                        format!(
                            "chatter on the {name} axis: {:.0} Hz, severity {:.1}",
                            now.frequency_hz, now.severity
                        ),
                        CHATTER_EVENT_SEVERITY,
                        if since != 0 { since } else { s.timestamp_ns },
                    );
                }
                // The figures of the episode's last sample: the end's own are the quiet cut's.
                (true, false) => self.event(
                    format!(
                        "chatter on the {name} axis ended: {:.0} Hz, severity {:.1}",
                        was.frequency_hz, was.severity
                    ),
                    CHATTER_EVENT_SEVERITY,
                    s.timestamp_ns,
                ),
                _ => {}
            }
        }
    }

    fn event(&mut self, message: String, severity: u16, monotonic_ns: u64) {
        self.events.push(MachineEvent {
            message,
            severity,
            monotonic_ns,
        });
    }

    /// Called often (every millisecond or so); at each update period closes the bin and
    /// returns the snapshot.
    pub fn tick(&mut self, now_ns: u64, utc_offset_ns: i128) -> Option<Snapshot> {
        let next = *self
            .next_tick_ns
            .get_or_insert(now_ns + self.settings.update_period_ns);
        if now_ns < next {
            return None;
        }
        // One tick per period; a stall does not produce a burst of them.
        let period = self.settings.update_period_ns.max(1);
        self.next_tick_ns = Some(next + period * ((now_ns - next) / period + 1));
        if self.online
            && self
                .last_rx_ns
                .is_none_or(|t| now_ns.saturating_sub(t) > self.settings.offline_timeout_ns)
        {
            self.online = false;
            self.agg.clear();
            let from = self.last.map_or("unknown".into(), |s| state_name(s.state));
            self.event(
                format!(
                    "{from} -> offline: no telemetry for {:.1} s",
                    self.settings.offline_timeout_ns as f64 * 1e-9
                ),
                700,
                now_ns,
            );
        }
        self.agg.close_bin();
        self.update_baseline(utc_offset_ns);
        Some(self.snapshot())
    }

    fn update_baseline(&mut self, utc_offset_ns: i128) {
        if !self.online || !self.agg.long_full() {
            return;
        }
        let Some(last) = self.last else { return };
        let mut changed = false;
        for i in 0..TELEMETRY_AXES {
            let w = self.agg.long(i);
            if let (true, Some(rms)) = (w.passive, w.displacement_rms_m) {
                let utc = (i128::from(last.timestamp_ns) + utc_offset_ns).max(0) as u64;
                // Once per full window of passive data (a window every 10 s, not every tick).
                let due = self.baseline.axis(i).is_none_or(|b| {
                    utc.saturating_sub(b.measured_utc_ns)
                        >= self.settings.update_period_ns * self.settings.long_bins as u64
                });
                if due {
                    self.baseline.set_axis(
                        i,
                        AxisBaseline {
                            displacement_rms_m: rms,
                            measured_utc_ns: utc,
                        },
                    );
                    changed = true;
                }
            }
        }
        if changed
            && let Some(path) = &self.settings.baseline_path
            && let Err(e) = save_baseline(path, &self.baseline)
        {
            self.baseline_errors.push(e.to_string());
        }
    }

    fn snapshot(&mut self) -> Snapshot {
        let online = self.online;
        let full = self.agg.long_full();
        let last = self.last.unwrap_or_default();
        let axes = std::array::from_fn(|i| {
            let short = self.agg.short(i);
            let long = self.agg.long(i);
            let reduction = match (self.baseline.axis(i), long.displacement_rms_m) {
                (Some(b), Some(rms)) => reduction_percent(rms, b.displacement_rms_m),
                _ => None,
            };
            AxisFigures {
                displacement_rms_1s_m: Figure::of(
                    short.displacement_rms_m,
                    self.agg.bins() >= self.settings.short_bins,
                    online,
                ),
                displacement_rms_10s_m: Figure::of(long.displacement_rms_m, full, online),
                vibration_reduction_percent: Figure::of(reduction, full, online),
                control_force_rms_n: Figure::of(long.force_rms_n, full, online),
                control_force_peak_n: Figure::of(long.force_peak_n, full, online),
                saturated_percent: Figure::of(long.saturated_percent, full, online),
            }
        });
        Snapshot {
            online,
            state: if online {
                state_name(last.state)
            } else {
                "offline".into()
            },
            state_code: last.state,
            fault_code: last.fault_code,
            fault_reason: fault_code_reason(last.fault_code),
            source_monotonic_ns: last.timestamp_ns,
            cycles: last.cycle,
            missed_deadlines: last.missed_deadlines,
            wake_latency_p99_us: Figure::of(self.agg.wake_latency_p99_us(), full, online),
            axes,
            chatter: std::array::from_fn(|i| ChatterFigures::of(&last.axes[i])),
            spindle_speed_rpm: last.spindle_speed_rpm,
            events: std::mem::take(&mut self.events),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lathe_telemetry::sample::{ControllerState, FLAG_MEASUREMENT_USED, FLAG_PASSIVE};

    const MS: u64 = 1_000_000;

    fn settings(path: Option<PathBuf>) -> FeedSettings {
        FeedSettings {
            update_period_ns: 100 * MS,
            short_bins: 10,
            long_bins: 100,
            offline_timeout_ns: 1000 * MS,
            baseline_path: path,
        }
    }

    fn sample(k: u64, state: ControllerState, flags: u32, amplitude_m: f64) -> TelemetrySample {
        let mut s = TelemetrySample {
            cycle: k,
            timestamp_ns: k * 100_000,
            run_id: 1,
            state: state as u32,
            ..Default::default()
        };
        for a in &mut s.axes {
            a.measured_m = if k.is_multiple_of(2) {
                amplitude_m
            } else {
                -amplitude_m
            };
            a.flags = FLAG_MEASUREMENT_USED | flags;
        }
        s
    }

    /// 10 kHz in, one snapshot per 100 ms out: 10 snapshots for 1 s of samples.
    #[test]
    fn snapshots_are_decimated_to_the_update_period() {
        let mut feed = Feed::new(settings(None), Baseline::default());
        let mut snapshots = 0;
        for k in 0..10_000u64 {
            let now = k * 100_000;
            feed.on_sample(&sample(k, ControllerState::Running, 0, 1e-8), now);
            snapshots += usize::from(feed.tick(now + 1, 0).is_some());
        }
        assert_eq!(
            snapshots, 9,
            "ticks at 100, 200, ... 900 ms of the first second"
        );
        let s = feed.tick(1_000 * MS + 1, 0).unwrap();
        assert!(s.online);
        assert_eq!(s.state, "running");
        assert_eq!(s.axes[0].displacement_rms_1s_m.quality, Quality::Good);
        assert_eq!(s.axes[0].displacement_rms_10s_m.quality, Quality::Uncertain);
        assert!((s.axes[0].displacement_rms_1s_m.value - 1e-8).abs() < 1e-12);
        assert_eq!(
            s.axes[0].vibration_reduction_percent.quality,
            Quality::NoData,
            "no passive baseline yet"
        );
        assert_eq!(
            s.events.len(),
            0,
            "the online event went out with the first snapshot"
        );
    }

    /// No sample for more than the timeout: offline (an event, BadNoCommunication); a sample
    /// of a new run: online again.
    #[test]
    fn offline_after_the_timeout_and_back_with_a_new_run() {
        let mut feed = Feed::new(settings(None), Baseline::default());
        assert!(
            feed.tick(0, 0).is_none(),
            "the first call only starts the clock"
        );
        feed.on_sample(&sample(0, ControllerState::Running, 0, 1e-8), 0);
        let first = feed.tick(100 * MS, 0).unwrap();
        assert!(first.online);
        assert!(
            first.events[0].message.contains("telemetry online"),
            "{:?}",
            first.events
        );
        let mut offline_at = None;
        for t in 2..30u64 {
            if let Some(s) = feed.tick(t * 100 * MS, 0)
                && !s.online
            {
                offline_at.get_or_insert((t, s));
            }
        }
        let (t, s) = offline_at.expect("went offline");
        assert_eq!(t, 11, "first tick more than 1 s after the last sample");
        assert_eq!(s.state, "offline");
        assert_eq!(
            s.axes[1].control_force_rms_n.quality,
            Quality::NoCommunication
        );
        assert!(
            s.events[0].message.contains("running -> offline"),
            "{:?}",
            s.events
        );
        let mut again = sample(0, ControllerState::Armed, 0, 1e-8);
        again.run_id = 2;
        feed.on_sample(&again, 3000 * MS);
        let s = feed.tick(3100 * MS, 0).unwrap();
        assert!(s.online);
        assert_eq!(s.state, "armed");
        assert!(
            s.events[0].message.contains("offline -> armed"),
            "{:?}",
            s.events
        );
    }

    #[test]
    fn a_fault_is_an_event_with_its_reason() {
        let mut feed = Feed::new(settings(None), Baseline::default());
        let _ = feed.tick(0, 0);
        feed.on_sample(&sample(0, ControllerState::Running, 0, 1e-8), 0);
        let mut f = sample(1, ControllerState::Faulted, 0, 1e-8);
        f.fault_code = 210;
        feed.on_sample(&f, 1);
        let s = feed.tick(100 * MS, 0).unwrap();
        let last = s.events.last().unwrap();
        assert_eq!(
            last.message,
            format!(
                "running -> faulted: {} (code 210)",
                lathe_control::fault_code_reason(210)
            )
        );
        assert!(last.message.contains("radial"), "{}", last.message);
        assert_eq!(last.severity, 800);
        assert_eq!(s.fault_code, 210);
        assert_eq!(s.state, "faulted");
    }

    /// FLAG_CHATTER set on the tangential axis: an event naming the axis, the frequency and the
    /// severity, the figures in the snapshot; cleared: an end event with the episode's figures.
    #[test]
    fn a_chatter_episode_is_two_events_and_the_snapshot_shows_it() {
        let mut feed = Feed::new(settings(None), Baseline::default());
        let _ = feed.tick(0, 0);
        let mut quiet = sample(0, ControllerState::Running, 0, 1e-8);
        quiet.spindle_speed_rpm = 2200.0;
        feed.on_sample(&quiet, 0);
        let _ = feed.tick(100 * MS, 0);
        let mut loud = sample(1, ControllerState::Running, FLAG_CHATTER, 1e-8);
        loud.spindle_speed_rpm = 2200.0;
        loud.axes[0].flags &= !FLAG_CHATTER;
        loud.axes[1].chatter_frequency_hz = 846.2;
        loud.axes[1].chatter_severity = 4.04;
        loud.axes[1].chatter_since_ns = 77;
        feed.on_sample(&loud, 1);
        let s = feed.tick(200 * MS, 0).unwrap();
        assert_eq!(s.events.len(), 1, "{:?}", s.events);
        let e = &s.events[0];
        assert_eq!(
            e.message,
            "chatter on the tangential axis: 846 Hz, severity 4.0"
        );
        assert_eq!(e.severity, CHATTER_EVENT_SEVERITY);
        assert_eq!(e.monotonic_ns, 77, "the episode's start");
        assert!(s.chatter[1].detected && !s.chatter[0].detected);
        assert_eq!(s.chatter[1].frequency_hz, 846.2);
        assert_eq!(s.spindle_speed_rpm, 2200.0);
        let mut again = loud;
        again.cycle = 2;
        again.axes[1].chatter_severity = 5.5;
        feed.on_sample(&again, 2);
        let mut over = sample(3, ControllerState::Running, 0, 1e-8);
        over.axes[1].chatter_severity = 1.1;
        feed.on_sample(&over, 3);
        let s = feed.tick(300 * MS, 0).unwrap();
        assert_eq!(
            s.events
                .iter()
                .map(|e| e.message.as_str())
                .collect::<Vec<_>>(),
            ["chatter on the tangential axis ended: 846 Hz, severity 5.5"]
        );
        assert!(!s.chatter[1].detected);
    }

    /// A full passive window sets the baseline, written to the state file; a later active
    /// window reports its reduction against it; a new feed (a gateway restart) reads it back.
    #[test]
    fn the_passive_baseline_is_kept_and_persisted() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("baseline.json");
        let mut feed = Feed::new(settings(Some(path.clone())), Baseline::default());
        let mut k = 0u64;
        let mut run = |feed: &mut Feed, flags: u32, amplitude: f64, seconds: u64| {
            for _ in 0..seconds * 10_000 {
                feed.on_sample(
                    &sample(k, ControllerState::Running, flags, amplitude),
                    k * 100_000,
                );
                let _ = feed.tick(k * 100_000 + 1, 0);
                k += 1;
            }
        };
        run(&mut feed, FLAG_PASSIVE, 100e-9, 11);
        let b = feed.baseline().radial.expect("a baseline");
        assert!((b.displacement_rms_m - 100e-9).abs() < 1e-12);
        assert!(feed.baseline_errors.is_empty());
        run(&mut feed, 0, 10e-9, 11);
        let s = feed.tick(k * 100_000 + 200 * MS, 0).unwrap();
        let r = s.axes[0].vibration_reduction_percent;
        assert_eq!(r.quality, Quality::Good);
        assert!((r.value - 90.0).abs() < 1e-6, "{r:?}");
        let restarted = crate::baseline::load_baseline(&path).unwrap();
        let (a, b) = (restarted.radial.unwrap(), feed.baseline().radial.unwrap());
        assert!((a.displacement_rms_m / b.displacement_rms_m - 1.0).abs() < 1e-12);
        assert_eq!(a.measured_utc_ns, b.measured_utc_ns);
        assert!(restarted.tangential.is_some());
    }
}
