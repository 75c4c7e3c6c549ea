//! The chatter detector's thread: off the control thread, it drains the probe readings the
//! control thread's [`ChatterTap`] pushes, runs the [`ChatterDetector`], publishes the verdicts
//! into [`ChatterShared`] (the telemetry sample carries them), logs each episode's start and
//! end as a warning (the journal's events), keeps the episodes for the run summary, and with
//! `supervisor.chatter_action = "fault"` asks the loop to latch fault 220 + axis.

use super::DaemonError;
use crate::config::{ChatterAction, Config};
use lathe_control::chatter_detector::{ChatterFeed, ChatterShared, ChatterTap, ProbeSample};
use lathe_control::{ChatterDetector, ChatterStatus, LoopShared, TelemetrySink};
use lathe_hal::{AXES, Axis};
use serde::Serialize;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// The ring between the control thread and the detector: 0.4 s at 10 kHz, room for the
/// detector thread's sleeps and a slow scheduler.
const RING_SAMPLES: usize = 4096;
/// How long the detector's thread sleeps when the ring is empty.
const IDLE: Duration = Duration::from_millis(2);

/// One chatter episode in the run summary.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ChatterEpisode {
    /// When the detector declared it, s from the first reading of the run.
    pub start_s: f64,
    /// The control cycle of the reading it was declared at.
    pub start_cycle: u64,
    /// When it ended, s (absent: still going when the run stopped).
    pub end_s: Option<f64>,
    /// The frequency at the peak severity, Hz.
    pub frequency_hz: f64,
    /// The highest severity (RMS over the quiet cut's) of the episode.
    pub peak_severity: f64,
    /// The spindle speed the detector was told then, rev/min.
    pub spindle_speed_rpm: f64,
    /// The depth of cut then, mm: `cutting.depth_of_cut_mm`, or on a depth ramp of the
    /// simulated lathe the ramp's depth at the reading's cycle (the simulated lathe's clock).
    pub depth_of_cut_mm: f64,
}

/// What the detector did in a run (the summary's `chatter`).
#[derive(Debug, Clone, Serialize)]
pub struct ChatterSummary {
    /// `supervisor.chatter_action`.
    pub action: &'static str,
    /// Readings the detector took.
    pub samples: u64,
    /// Readings the control thread could not hand over (ring full: the detector's thread was
    /// starved).
    pub dropped: u64,
    /// The spindle speed it was told last, rev/min.
    pub set_speed_rpm: f64,
    /// The speed it took the periodic part out at by the end, rev/min.
    pub used_speed_rpm: f64,
    /// Whether that came from the probe's own harmonics.
    pub speed_refined: bool,
    /// Per axis (radial, tangential), the episodes.
    pub episodes: [Vec<ChatterEpisode>; AXES],
}

/// The running detector thread.
pub(super) struct ChatterThread {
    handle: JoinHandle<ChatterSummary>,
    stop: Arc<AtomicBool>,
}

/// Wraps the control thread's telemetry sink in the tap and starts the detector's thread, when
/// `supervisor.chatter_action` is not "off"; the sink to give the control loop.
pub(super) fn start_chatter(
    config: &Config,
    options: &super::RunOptions,
    telemetry: Box<dyn TelemetrySink + Send>,
    shared: &Arc<LoopShared>,
    chatter: &Arc<ChatterShared>,
) -> Result<(Box<dyn TelemetrySink + Send>, Option<ChatterThread>), DaemonError> {
    let action = config.supervisor.chatter_action;
    if action == ChatterAction::Off {
        return Ok((telemetry, None));
    }
    let rate_hz = config.controller.loop_rate_hz;
    let detector = ChatterDetector::new(
        config.chatter.settings(rate_hz),
        config.cutting.spindle_speed_rpm,
    )
    .map_err(|e| DaemonError::Thread(format!("[chatter]: {e}")))?;
    let (tap, feed) = ChatterTap::new(telemetry, RING_SAMPLES);
    let stop = Arc::new(AtomicBool::new(false));
    let worker = Worker {
        detector,
        feed,
        action,
        loop_shared: Arc::clone(shared),
        chatter: Arc::clone(chatter),
        stop: Arc::clone(&stop),
        set_rpm: config.cutting.spindle_speed_rpm,
        depth: DepthOfCut {
            configured_mm: config.cutting.depth_of_cut_mm,
            ramp: options.depth_ramp.zip(options.duration_s),
            tick_s: 1.0 / rate_hz,
        },
        first_ns: None,
        samples: 0,
        episodes: [Vec::new(), Vec::new()],
        since_ns: [0; AXES],
        driving: None,
    };
    let handle = std::thread::Builder::new()
        .name("lathe-avc-chatter".into())
        .spawn(move || worker.run())
        .map_err(|e| DaemonError::Thread(format!("starting the chatter thread: {e}")))?;
    tracing::info!(
        "chatter detector on (supervisor.chatter_action = {:?}), spindle at {} rev/min",
        action.as_str(),
        config.cutting.spindle_speed_rpm
    );
    Ok((Box::new(tap), Some(ChatterThread { handle, stop })))
}

/// Stops the detector's thread after it has taken what the loop left in the ring.
pub(super) fn stop_chatter(thread: Option<ChatterThread>) -> Option<ChatterSummary> {
    let t = thread?;
    t.stop.store(true, Ordering::Release);
    match t.handle.join() {
        Ok(summary) => Some(summary),
        Err(_) => {
            tracing::error!("the chatter detector's thread panicked");
            None
        }
    }
}

struct Worker {
    detector: ChatterDetector,
    feed: ChatterFeed,
    action: ChatterAction,
    loop_shared: Arc<LoopShared>,
    chatter: Arc<ChatterShared>,
    stop: Arc<AtomicBool>,
    set_rpm: f64,
    depth: DepthOfCut,
    first_ns: Option<u64>,
    samples: u64,
    episodes: [Vec<ChatterEpisode>; AXES],
    /// Per axis, the time stamp of the reading the episode in progress began at (0: none).
    since_ns: [u64; AXES],
    driving: Option<bool>,
}

impl Worker {
    fn run(mut self) -> ChatterSummary {
        loop {
            // Read the flag before draining: what the loop pushed before it stopped is taken.
            let stopping = self.stop.load(Ordering::Acquire);
            if let Some(rpm) = self.chatter.take_speed_request_rpm() {
                self.set_speed(rpm);
            }
            let mut took = false;
            while let Ok(sample) = self.feed.ring.pop() {
                self.take(&sample);
                took = true;
            }
            if stopping {
                return self.summary();
            }
            if !took {
                std::thread::sleep(IDLE);
            }
        }
    }

    fn set_speed(&mut self, rpm: f64) {
        tracing::info!("chatter detector: spindle speed set to {rpm:.1} rev/min");
        self.set_rpm = rpm;
        self.detector.set_spindle_speed_rpm(rpm);
    }

    fn take(&mut self, sample: &ProbeSample) {
        let first = *self.first_ns.get_or_insert(sample.timestamp_ns);
        let t_s = sample.timestamp_ns.saturating_sub(first) as f64 * 1e-9;
        self.samples += 1;
        let before = self.detector.status();
        if self
            .driving
            .replace(sample.driving)
            .is_some_and(|d| d != sample.driving)
        {
            // The tool is now another system (passive after a fault, controlled after a
            // reset): what the detector learned of the quiet cut no longer holds.
            tracing::info!(
                "chatter detector: the loop {} driving the actuators, learning the quiet cut anew",
                if sample.driving { "started" } else { "stopped" }
            );
            self.detector.restart();
        }
        let now = self.detector.update(sample.displacement_m);
        for (i, (was, is)) in before.iter().zip(&now).enumerate() {
            self.track(i, was, is, t_s, sample.cycle);
            self.since_ns[i] = match (was.detected, is.detected) {
                (false, true) => sample.timestamp_ns,
                (_, false) => 0,
                (true, true) => self.since_ns[i],
            };
            self.chatter.publish(i, is, self.since_ns[i]);
        }
    }

    /// Starts, follows and ends episodes of axis `i`.
    fn track(&mut self, i: usize, was: &ChatterStatus, is: &ChatterStatus, t_s: f64, cycle: u64) {
        let axis = Axis::ALL[i];
        match (was.detected, is.detected) {
            (false, true) => {
                tracing::warn!(
                    "chatter on the {axis} axis at {:.0} Hz, severity {:.1} ({t_s:.3} s into the run)",
                    is.frequency_hz,
                    is.severity,
                );
                self.episodes[i].push(ChatterEpisode {
                    start_s: t_s,
                    start_cycle: cycle,
                    end_s: None,
                    frequency_hz: is.frequency_hz,
                    peak_severity: is.severity,
                    spindle_speed_rpm: self.set_rpm,
                    depth_of_cut_mm: self.depth.at_mm(self.samples),
                });
                if self.action == ChatterAction::Fault {
                    let code = u32::try_from(i + 1).unwrap_or(u32::MAX);
                    self.loop_shared
                        .chatter_fault
                        .store(code, Ordering::Release);
                }
            }
            (true, true) => {
                if let Some(e) = self.episodes[i].last_mut()
                    && is.severity > e.peak_severity
                {
                    e.peak_severity = is.severity;
                    e.frequency_hz = is.frequency_hz;
                }
            }
            (true, false) => {
                if let Some(e) = self.episodes[i].last_mut() {
                    e.end_s = Some(t_s);
                    tracing::warn!(
                        "chatter on the {axis} axis ended after {:.3} s (peak severity {:.1} at {:.0} Hz)",
                        t_s - e.start_s,
                        e.peak_severity,
                        e.frequency_hz
                    );
                }
            }
            (false, false) => {}
        }
    }

    fn summary(self) -> ChatterSummary {
        ChatterSummary {
            action: self.action.as_str(),
            samples: self.samples,
            dropped: self.feed.dropped.load(Ordering::Relaxed),
            set_speed_rpm: self.set_rpm,
            used_speed_rpm: self.detector.spindle_speed_rpm(),
            speed_refined: self.detector.speed_refined(),
            episodes: self.episodes,
        }
    }
}

/// The depth being cut, for the episodes.
struct DepthOfCut {
    configured_mm: f64,
    /// The simulated lathe's depth ramp and the run's length, s.
    ramp: Option<(crate::plant::DepthRampMm, f64)>,
    tick_s: f64,
}

impl DepthOfCut {
    /// The depth at the `samples`-th reading, mm.
    fn at_mm(&self, samples: u64) -> f64 {
        self.ramp.map_or(self.configured_mm, |(ramp, duration_s)| {
            ramp.depth_at_mm(samples.saturating_sub(1) as f64 * self.tick_s, duration_s)
        })
    }
}
