//! The windowed figures of the telemetry stream, computed on the gateway's feed thread and
//! handed to the OPC UA side at the update rate (the 10 kHz stream never reaches the network).
//!
//! Samples go into bins of one update period (100 ms by default); a window (1 s, 10 s) is the
//! sum of its latest bins, so each update costs a few hundred additions whatever the sample
//! rate. Per bin and axis: the count, sum and sum of squares of the probe readings that the
//! estimator used (about a reference reading, so the small dynamic part keeps its digits next to
//! the static deflection), the same of the applied force, its peak magnitude and the saturated
//! count. Only samples in the `running` state count, as in the daemon's own summary
//! (`AxisStats`); the displacement RMS is about the window's own mean (the dynamic displacement).

use lathe_telemetry::TelemetrySample;
use lathe_telemetry::sample::{
    ControllerState, FLAG_FORCE_SATURATED, FLAG_MEASUREMENT_USED, FLAG_PASSIVE,
    FLAG_STROKE_LIMITED, TELEMETRY_AXES,
};
use std::collections::VecDeque;

/// One axis of one bin.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct AxisBin {
    readings: u64,
    sum_m: f64,
    sum_sq_m2: f64,
    commands: u64,
    force_sum_sq_n2: f64,
    force_peak_n: f64,
    saturated: u64,
    passive: u64,
}

impl AxisBin {
    fn add(&mut self, other: &AxisBin) {
        self.readings += other.readings;
        self.sum_m += other.sum_m;
        self.sum_sq_m2 += other.sum_sq_m2;
        self.commands += other.commands;
        self.force_sum_sq_n2 += other.force_sum_sq_n2;
        self.force_peak_n = self.force_peak_n.max(other.force_peak_n);
        self.saturated += other.saturated;
        self.passive += other.passive;
    }
}

#[derive(Debug, Clone, Default)]
struct Bin {
    axes: [AxisBin; TELEMETRY_AXES],
    wake_latency_ns: Vec<u32>,
}

/// The figures of one axis over one window.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AxisWindow {
    /// Probe readings in the window.
    pub readings: u64,
    /// RMS of the readings about the window's mean, m (`None` with fewer than 2 readings).
    pub displacement_rms_m: Option<f64>,
    /// RMS of the applied force, N (`None` without commands).
    pub force_rms_n: Option<f64>,
    /// Largest applied force magnitude, N.
    pub force_peak_n: Option<f64>,
    /// Share of the commands clipped by the force limit or the stroke guard, percent.
    pub saturated_percent: Option<f64>,
    /// True when every sample of the window was passive (`FLAG_PASSIVE`).
    pub passive: bool,
}

fn axis_window(b: &AxisBin) -> AxisWindow {
    let rms = (b.readings > 1).then(|| {
        let n = b.readings as f64;
        let mean = b.sum_m / n;
        (b.sum_sq_m2 / n - mean * mean).max(0.0).sqrt()
    });
    let commands = (b.commands > 0).then_some(b.commands as f64);
    AxisWindow {
        readings: b.readings,
        displacement_rms_m: rms,
        force_rms_n: commands.map(|n| (b.force_sum_sq_n2 / n).sqrt()),
        force_peak_n: commands.map(|_| b.force_peak_n),
        saturated_percent: commands.map(|n| 100.0 * b.saturated as f64 / n),
        passive: b.commands > 0 && b.passive == b.commands,
    }
}

/// Windowed aggregation of the telemetry samples.
#[derive(Debug, Clone)]
pub struct Aggregator {
    bins_short: usize,
    bins_long: usize,
    /// Finished bins, newest last (at most `bins_long`).
    done: VecDeque<Bin>,
    current: Bin,
    reference_m: [Option<f64>; TELEMETRY_AXES],
}

impl Aggregator {
    /// Windows of `bins_short` and `bins_long` bins (10 and 100 at 100 ms: 1 s and 10 s).
    pub fn new(bins_short: usize, bins_long: usize) -> Self {
        let bins_long = bins_long.max(1);
        Self {
            bins_short: bins_short.clamp(1, bins_long),
            bins_long,
            done: VecDeque::with_capacity(bins_long),
            current: Bin::default(),
            reference_m: [None; TELEMETRY_AXES],
        }
    }

    /// Adds one sample to the current bin.
    pub fn add(&mut self, s: &TelemetrySample) {
        self.current.wake_latency_ns.push(s.wake_latency_ns);
        if s.state != ControllerState::Running as u32 {
            return;
        }
        for (i, a) in s.axes.iter().enumerate() {
            let bin = &mut self.current.axes[i];
            if a.flags & FLAG_MEASUREMENT_USED != 0 && a.measured_m.is_finite() {
                let reference = *self.reference_m[i].get_or_insert(a.measured_m);
                let x = a.measured_m - reference;
                bin.readings += 1;
                bin.sum_m += x;
                bin.sum_sq_m2 += x * x;
            }
            if a.force_applied_n.is_finite() {
                bin.commands += 1;
                bin.force_sum_sq_n2 += a.force_applied_n * a.force_applied_n;
                bin.force_peak_n = bin.force_peak_n.max(a.force_applied_n.abs());
                bin.saturated +=
                    u64::from(a.flags & (FLAG_FORCE_SATURATED | FLAG_STROKE_LIMITED) != 0);
                bin.passive += u64::from(a.flags & FLAG_PASSIVE != 0);
            }
        }
    }

    /// Closes the current bin (called once per update period).
    pub fn close_bin(&mut self) {
        if self.done.len() == self.bins_long {
            self.done.pop_front();
        }
        self.done.push_back(std::mem::take(&mut self.current));
    }

    /// Forgets everything (the daemon went offline or restarted).
    pub fn clear(&mut self) {
        self.done.clear();
        self.current = Bin::default();
        self.reference_m = [None; TELEMETRY_AXES];
    }

    /// Finished bins held (the long window is full at `bins_long`).
    pub fn bins(&self) -> usize {
        self.done.len()
    }

    fn sum(&self, n: usize, axis: usize) -> AxisBin {
        let mut total = AxisBin::default();
        for b in self.done.iter().rev().take(n) {
            total.add(&b.axes[axis]);
        }
        total
    }

    /// The short window (1 s) of an axis, over the finished bins.
    pub fn short(&self, axis: usize) -> AxisWindow {
        axis_window(&self.sum(self.bins_short, axis))
    }

    /// The long window (10 s) of an axis, over the finished bins.
    pub fn long(&self, axis: usize) -> AxisWindow {
        axis_window(&self.sum(self.bins_long, axis))
    }

    /// True when the long window is full.
    pub fn long_full(&self) -> bool {
        self.done.len() == self.bins_long
    }

    /// 99th percentile of the wake latency over the long window, us (`None` without samples).
    pub fn wake_latency_p99_us(&self) -> Option<f64> {
        let mut all: Vec<u32> = self
            .done
            .iter()
            .flat_map(|b| b.wake_latency_ns.iter().copied())
            .collect();
        if all.is_empty() {
            return None;
        }
        let k = ((all.len() as f64) * 0.99).ceil() as usize;
        let k = k.clamp(1, all.len()) - 1;
        let (_, v, _) = all.select_nth_unstable(k);
        Some(f64::from(*v) / 1000.0)
    }
}

/// Vibration reduction against a passive baseline, percent: 100 (1 - active / passive).
pub fn reduction_percent(active_rms_m: f64, passive_rms_m: f64) -> Option<f64> {
    (passive_rms_m > 0.0 && active_rms_m.is_finite())
        .then(|| 100.0 * (1.0 - active_rms_m / passive_rms_m))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(x_m: f64, force_n: f64, flags: u32, latency_ns: u32) -> TelemetrySample {
        let mut s = TelemetrySample {
            state: ControllerState::Running as u32,
            wake_latency_ns: latency_ns,
            ..Default::default()
        };
        for a in &mut s.axes {
            a.measured_m = x_m;
            a.force_applied_n = force_n;
            a.flags = FLAG_MEASUREMENT_USED | flags;
        }
        s
    }

    /// 10 kHz, 100 ms bins: a 5 um static deflection plus a 100 nm-amplitude sine at 137 Hz
    /// has a dynamic RMS of 100/sqrt(2) nm over whole windows; the force a 2 N sine, RMS
    /// sqrt(2) N, peak 2 N.
    #[test]
    fn the_rms_of_a_known_sine_about_its_mean() {
        let mut agg = Aggregator::new(10, 100);
        let rate_hz = 10_000.0;
        for k in 0..(100 * 1000) {
            let t = k as f64 / rate_hz;
            let w = 2.0 * std::f64::consts::PI * 137.0 * t;
            agg.add(&sample(5e-6 + 100e-9 * w.sin(), 2.0 * w.cos(), 0, 1000));
            if k % 1000 == 999 {
                agg.close_bin();
            }
        }
        assert!(agg.long_full());
        let long = agg.long(0);
        let short = agg.short(1);
        let expect = 100e-9 / 2f64.sqrt();
        assert!((long.displacement_rms_m.unwrap() / expect - 1.0).abs() < 1e-3);
        assert!((short.displacement_rms_m.unwrap() / expect - 1.0).abs() < 1e-3);
        assert!((long.force_rms_n.unwrap() - 2f64.sqrt()).abs() < 1e-3);
        assert!((long.force_peak_n.unwrap() - 2.0).abs() < 1e-3);
        assert_eq!(long.readings, 100_000);
        assert_eq!(short.readings, 10_000);
        assert_eq!(long.saturated_percent, Some(0.0));
        assert!(!long.passive);
    }

    /// Bins slide: the short window holds the last 10 bins, the long the last 100; older
    /// samples leave. The saturated share and the p99 latency are over the long window.
    #[test]
    fn windows_slide_and_count_saturation_and_latency() {
        let mut agg = Aggregator::new(2, 4);
        for bin in 0..6 {
            for k in 0..100 {
                let flags = if bin >= 4 { FLAG_FORCE_SATURATED } else { 0 };
                let x = if k % 2 == 0 { 1e-6 } else { -1e-6 };
                agg.add(&sample(x * f64::from(bin + 1), 1.0, flags, k * 1000));
            }
            agg.close_bin();
        }
        assert_eq!(agg.bins(), 4);
        // Short: bins 4 and 5 (amplitudes 5 and 6 um).
        let short = agg.short(0);
        let expect = ((25.0 + 36.0) / 2.0f64).sqrt() * 1e-6;
        assert!((short.displacement_rms_m.unwrap() / expect - 1.0).abs() < 1e-9);
        assert_eq!(short.saturated_percent, Some(100.0));
        assert_eq!(agg.long(0).saturated_percent, Some(50.0));
        assert_eq!(agg.long(0).readings, 400);
        // Latencies 0..99 us in every bin: p99 is 98 us (ceil(0.99 n)-th smallest).
        assert_eq!(agg.wake_latency_p99_us(), Some(98.0));
    }

    /// Samples outside `running` count for the latency only; passive windows are flagged.
    #[test]
    fn only_running_samples_count_and_passive_windows_are_known() {
        let mut agg = Aggregator::new(1, 2);
        let mut s = sample(1e-6, 1.0, 0, 5000);
        s.state = ControllerState::Faulted as u32;
        agg.add(&s);
        agg.close_bin();
        assert_eq!(agg.long(0).readings, 0);
        assert_eq!(agg.long(0).displacement_rms_m, None);
        assert_eq!(agg.wake_latency_p99_us(), Some(5.0));
        for k in 0..10 {
            agg.add(&sample(f64::from(k) * 1e-9, 0.0, FLAG_PASSIVE, 0));
        }
        agg.close_bin();
        assert!(agg.short(0).passive);
        assert!(!agg.long(0).passive || agg.long(0).readings == 10);
        agg.clear();
        assert_eq!(agg.bins(), 0);
    }

    #[test]
    fn reduction_against_the_baseline() {
        assert_eq!(reduction_percent(10e-9, 100e-9), Some(90.0));
        assert_eq!(reduction_percent(10e-9, 0.0), None);
    }
}
