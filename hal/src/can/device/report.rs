//! What the emulator saw and did ([`DeviceReport`]), and the running statistics behind it.

use serde::Serialize;

use super::DeviceEmulator;
use crate::AXES;
use crate::can::codec::{NmtState, Node};

/// What the emulator saw and did, for `can-device --summary`.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
#[allow(non_snake_case)]
pub struct DeviceReport {
    /// Frames received, whatever the nodes made of them (in `can-device`, whose filters pass
    /// SYNC, RPDO and NMT: every master's frame on the bus).
    pub frames_received: u64,
    /// SYNC frames received (answered or not).
    pub syncs: u64,
    /// Plant ticks advanced (one per SYNC after the first, until silent).
    pub plant_steps: u64,
    /// TPDOs sent.
    pub tpdos_sent: u64,
    /// RPDOs the amplifier took.
    pub rpdos_received: u64,
    /// Of those, with the enable bit set.
    pub rpdos_enabled: u64,
    /// RPDOs whose counter did not follow the previous one (each acted as zero force and
    /// was answered with EMCY 0x8200).
    pub rpdo_counter_errors: u64,
    /// Times the amplifier's RPDO timeout expired (zero force, EMCY 0x8250).
    pub rpdo_timeouts: u64,
    /// EMCY frames sent.
    pub emcys_sent: u64,
    /// Ticks advanced without a new RPDO since the previous SYNC (the last command held).
    pub ticks_without_new_rpdo: u64,
    /// NMT commands received.
    pub nmt_commands: u64,
    /// Frames that were not for these nodes or did not decode.
    pub ignored_frames: u64,
    /// The command the amplifier holds: force per axis, N (the last RPDO taken; zero after an
    /// RPDO timeout, a counter error, or leaving operational).
    pub last_command_force_N: [f64; AXES],
    /// The command the amplifier holds: enable bit.
    pub last_command_enabled: bool,
    /// The force the amplifier drives: zero when it is not operational or holds a disabled
    /// command, else the actuators' force at the end of the last tick advanced, per axis, N.
    pub output_force_N: [f64; AXES],
    /// RMS of the true tool displacement over the ticks advanced, per axis, m.
    pub truth_rms_m: [f64; AXES],
    /// RMS about its mean (the dynamic part), per axis, m.
    pub truth_dynamic_rms_m: [f64; AXES],
    /// The fault shown, and at which SYNC (0-based) it started.
    pub fault: Option<(&'static str, u64)>,
    /// How the amplifier applied commands: "sync" or "arrival".
    pub amplifier_apply: &'static str,
    /// Sample-to-actuation delay of the commands applied, in plant time, us.
    pub actuation_delay_us: DelayStats,
    /// The same on the clock the frames came with (the wall clock in `can-device`), us.
    pub actuation_delay_clock_us: DelayStats,
    /// How a bus off was signalled: "error frame" or "EMCY (error frame refused)".
    pub bus_off_signalled_by: Option<&'static str>,
    /// What started a cycle: "sync" or "probe" (the probe's own clock).
    pub cycle: &'static str,
    /// Probe-timed cycle: samples the probe took on its own clock.
    pub probe_samples: u64,
    /// Probe-timed cycle: the drift of the probe's clock against the loop period, ppm.
    pub probe_drift_ppm: f64,
    /// Wire time added to each command's arrival (a virtual interface has none), us.
    pub added_wire_time_us: f64,
    /// Probe-timed cycle: times the emulator fell more than a period behind its probe clock (its
    /// process stalled) and sent the samples it owed at once, late.
    pub probe_clock_stalls: u64,
}

/// Smallest, mean and largest of a series of delays, us.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DelayStats {
    /// Values recorded.
    pub count: u64,
    /// Smallest, us.
    pub min: f64,
    /// Mean, us.
    pub mean: f64,
    /// Largest, us.
    pub max: f64,
}

impl Default for DelayStats {
    fn default() -> Self {
        Self {
            count: 0,
            min: f64::NAN,
            mean: f64::NAN,
            max: f64::NAN,
        }
    }
}

impl DelayStats {
    pub(super) fn push(&mut self, us: f64) {
        if self.count == 0 {
            (self.min, self.mean, self.max) = (us, 0.0, us);
        }
        self.count += 1;
        self.min = self.min.min(us);
        self.max = self.max.max(us);
        self.mean += (us - self.mean) / self.count as f64;
    }
}

/// Running mean and variance (Welford), per axis.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct RunningStats {
    pub(super) n: u64,
    mean: [f64; AXES],
    m2: [f64; AXES],
    sum_sq: [f64; AXES],
}

impl RunningStats {
    pub(super) fn push(&mut self, x: [f64; AXES]) {
        self.n += 1;
        let n = self.n as f64;
        for (i, &xi) in x.iter().enumerate() {
            let delta = xi - self.mean[i];
            self.mean[i] += delta / n;
            self.m2[i] += delta * (xi - self.mean[i]);
            self.sum_sq[i] += xi * xi;
        }
    }

    fn rms(&self) -> [f64; AXES] {
        let n = self.n.max(1) as f64;
        self.sum_sq.map(|s| (s / n).sqrt())
    }

    fn dynamic_rms(&self) -> [f64; AXES] {
        let n = self.n.max(1) as f64;
        self.m2.map(|m| (m / n).sqrt())
    }
}

impl DeviceEmulator {
    /// The report so far.
    pub fn report(&self) -> DeviceReport {
        let mut report = self.report.clone();
        report.plant_steps = self.stats.n;
        report.truth_rms_m = self.stats.rms();
        report.truth_dynamic_rms_m = self.stats.dynamic_rms();
        report.last_command_force_N = self.command.force_n;
        report.last_command_enabled = self.command.enable;
        let driving = self.state(Node::Amplifier) == NmtState::Operational && self.command.enable;
        report.output_force_N = if driving {
            self.plant.actuator_force_n()
        } else {
            [0.0; AXES]
        };
        report
    }
}
