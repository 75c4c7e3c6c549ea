//! The safety supervisor: the controller's state machine and the fault checks that run every
//! cycle on the control thread (no allocation, no locks).
//!
//! States: `Idle` (not started) -> `Armed` (hardware active, zero force) -> `Running` (the law
//! drives the actuators) -> `Faulted` (latched: zero force until a deliberate reset or a
//! restart) -> `Stopped` (after the last zero-force write).

use crate::law::AxisOutput;
use lathe_hal::{AXES, Axis, Reading, RtError};
use std::fmt;

/// The controller's state, as published in telemetry (the numbers are part of the telemetry
/// format).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
#[repr(u32)]
pub enum ControllerState {
    /// Not started.
    Idle = 0,
    /// Hardware active, zero force.
    Armed = 1,
    /// The control law drives the actuators.
    Running = 2,
    /// A fault is latched; zero force.
    Faulted = 3,
    /// Stopped after the last zero-force write.
    Stopped = 4,
}

impl ControllerState {
    /// Lower-case name for displays and records.
    pub fn name(self) -> &'static str {
        match self {
            Self::Idle => "idle",
            Self::Armed => "armed",
            Self::Running => "running",
            Self::Faulted => "faulted",
            Self::Stopped => "stopped",
        }
    }

    /// From the telemetry number; `None` for a value this build does not know.
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            0 => Self::Idle,
            1 => Self::Armed,
            2 => Self::Running,
            3 => Self::Faulted,
            4 => Self::Stopped,
            _ => return None,
        })
    }
}

/// The code of a HAL read failure of kind index 0; the kind's index is added (below 50).
pub const HAL_READ_CODE: u32 = 400;
/// The code of a HAL write failure of kind index 0; the kind's index is added (below 50).
pub const HAL_WRITE_CODE: u32 = 450;

/// A reason to stop driving the actuators.
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// The probe sent NaN or infinity.
    ProbeNotFinite(Axis),
    /// The reading is beyond the probe's range, or the device flagged it.
    ProbeOutOfRange(Axis, f64),
    /// The probe reports a sensor fault: neither axis's value is a measurement.
    ProbeSensorFault,
    /// No fresh reading for this many cycles in a row.
    ProbeMissing(Axis, u32),
    /// The same value this many cycles in a row.
    ProbeStuck(Axis, u32),
    /// The force limit or the stroke guard was active this many cycles in a row.
    LimitExceeded(Axis, u32),
    /// The dynamic displacement RMS (m) above the vibration limit (m) while the law drove.
    Vibration(Axis, f64, f64),
    /// The online chatter detector declared chatter and `supervisor.chatter_action` is
    /// "fault".
    Chatter(Axis),
    /// Deadlines missed in this many cycles in a row.
    DeadlineStreak(u32),
    /// The HAL's read failed.
    HalRead(RtError),
    /// The HAL's write failed.
    HalWrite(RtError),
}

impl Fault {
    /// A stable numeric code for telemetry: 1xx probe, 2xx limits, 3xx timing, 4xx HAL.
    /// [`fault_code_reason`](crate::fault_code_reason) gives each a short text.
    ///
    /// | code | fault |
    /// | --- | --- |
    /// | 100 + axis | probe reading not finite |
    /// | 110 + axis | probe reading out of range (or flagged by the device) |
    /// | 120 + axis | probe reading missing (no fresh one for too many cycles) |
    /// | 130 + axis | probe reading stuck |
    /// | 140 | probe sensor fault (both axes) |
    /// | 200 + axis | actuator at its force or stroke limit too long |
    /// | 210 + axis | vibration above its limit |
    /// | 220 + axis | chatter detected (`supervisor.chatter_action = "fault"`) |
    /// | 300 | deadline streak |
    /// | 400 + kind | HAL read failed, kind = [`lathe_hal::ErrorKind::index`] (0..50) |
    /// | 450 + kind | HAL write failed, kind as for read |
    ///
    /// Axis 0 is radial, 1 tangential. The kinds: 0 other, 1 lifecycle, 2 timeout, 3 stale
    /// data, 4 invalid command, 5 device fault, 6 link lost, 7 bus, 8 overrun, 9 protocol,
    /// 10 bus intruder, 11 clock, 12 I/O, 13 configuration (so 402 is a probe timeout on
    /// read, 458 a full transmit queue on write).
    pub fn code(&self) -> u32 {
        let axis = |a: &Axis| a.index() as u32;
        match self {
            Fault::ProbeNotFinite(a) => 100 + axis(a),
            Fault::ProbeOutOfRange(a, _) => 110 + axis(a),
            Fault::ProbeSensorFault => 140,
            Fault::ProbeMissing(a, _) => 120 + axis(a),
            Fault::ProbeStuck(a, _) => 130 + axis(a),
            Fault::LimitExceeded(a, _) => 200 + axis(a),
            Fault::Vibration(a, _, _) => 210 + axis(a),
            Fault::Chatter(a) => 220 + axis(a),
            Fault::DeadlineStreak(_) => 300,
            Fault::HalRead(e) => HAL_READ_CODE + u32::from(e.kind().index()),
            Fault::HalWrite(e) => HAL_WRITE_CODE + u32::from(e.kind().index()),
        }
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Fault::ProbeNotFinite(a) => write!(f, "{a} probe reading is not a finite number"),
            Fault::ProbeOutOfRange(a, v) => write!(
                f,
                "{a} probe reading {v:e} m is out of range (or flagged by the device)"
            ),
            Fault::ProbeSensorFault => f.write_str(
                "probe sensor fault: neither the radial nor the tangential reading is a measurement",
            ),
            Fault::ProbeMissing(a, n) => {
                write!(f, "{a} probe sent no fresh reading for {n} cycles")
            }
            Fault::ProbeStuck(a, n) => {
                write!(f, "{a} probe reading did not change for {n} cycles (stuck)")
            }
            Fault::LimitExceeded(a, n) => write!(
                f,
                "{a} actuator at its force or stroke limit for {n} cycles in a row"
            ),
            Fault::Vibration(a, rms, limit) => write!(
                f,
                "{a} tool vibrates at {:.3} um RMS while controlled, above the limit of {:.3} um (supervisor.vibration_limit_m): the loop is unstable or does not fit the machine",
                rms * 1e6,
                limit * 1e6
            ),
            Fault::Chatter(a) => write!(
                f,
                "{a} tool chatters (the online detector, supervisor.chatter_action = \"fault\"): lower the depth of cut or move the spindle speed into a lobe pocket (`lathe-avc lobes`)"
            ),
            Fault::DeadlineStreak(n) => write!(f, "deadlines missed in {n} cycles in a row"),
            Fault::HalRead(e) => write!(f, "HAL read failed: {e}"),
            Fault::HalWrite(e) => write!(f, "HAL write failed: {e}"),
        }
    }
}

/// Per-axis limits the supervisor checks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisLimits {
    /// Probe range, +/- m.
    pub probe_range_m: f64,
}

/// The supervisor's thresholds (the app fills them from `[supervisor]`; the defaults are the
/// configuration's).
#[derive(Debug, Clone, PartialEq)]
pub struct SupervisorSettings {
    /// Cycles in a row without a fresh probe reading that count as a fault.
    pub probe_stale_cycles: u32,
    /// Cycles in a row with an identical probe value that count as a fault.
    pub probe_stuck_cycles: u32,
    /// Cycles in a row at the force or stroke limit that count as a fault.
    pub limit_exceeded_cycles: u32,
    /// Missed deadlines in a row that count as a fault.
    pub missed_deadline_streak: u32,
    /// m RMS; while the law drives, the probe's dynamic displacement RMS above this is a fault.
    /// 0 turns the check off.
    pub vibration_limit_m: f64,
    /// Cycles, the time constant of the running mean and RMS the vibration check uses.
    pub vibration_window_cycles: u32,
}

impl Default for SupervisorSettings {
    fn default() -> Self {
        Self {
            probe_stale_cycles: 5,
            probe_stuck_cycles: 200,
            limit_exceeded_cycles: 1000,
            missed_deadline_streak: 50,
            vibration_limit_m: 1e-6,
            vibration_window_cycles: 1000,
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct AxisCounters {
    missing: u32,
    stuck: u32,
    last_value: f64,
    at_limit: u32,
    vibration: RunningRms,
}

/// An exponentially weighted mean and variance of the probe reading (time constant `1/alpha`
/// readings): O(1) per reading, no history.
#[derive(Debug, Clone, Copy, Default)]
struct RunningRms {
    started: bool,
    mean_m: f64,
    variance_m2: f64,
    /// Readings in a row with the RMS above the limit.
    above: u32,
}

impl RunningRms {
    /// Adds a reading: the mean follows with weight `alpha_mean`, the variance about it with
    /// `alpha`.
    fn push(&mut self, y_m: f64, alpha_mean: f64, alpha: f64) {
        if !self.started {
            *self = Self {
                started: true,
                mean_m: y_m,
                ..Self::default()
            };
            return;
        }
        let d = y_m - self.mean_m;
        self.mean_m += alpha_mean * d;
        self.variance_m2 = (1.0 - alpha) * (self.variance_m2 + alpha * d * d);
    }
}

/// The state machine and its counters.
#[derive(Debug, Clone)]
pub struct Supervisor {
    config: SupervisorSettings,
    limits: [AxisLimits; AXES],
    state: ControllerState,
    axes: [AxisCounters; AXES],
    deadline_streak: u32,
}

impl Supervisor {
    /// An idle supervisor.
    pub fn new(config: SupervisorSettings, limits: [AxisLimits; AXES]) -> Self {
        Self {
            config,
            limits,
            state: ControllerState::Idle,
            axes: [AxisCounters::default(); AXES],
            deadline_streak: 0,
        }
    }

    /// The current state.
    pub fn state(&self) -> ControllerState {
        self.state
    }

    /// Whether the law may drive the actuators.
    pub fn drives(&self) -> bool {
        self.state == ControllerState::Running
    }

    /// Idle -> Armed (hardware activated).
    pub fn arm(&mut self) {
        if self.state == ControllerState::Idle {
            self.state = ControllerState::Armed;
        }
    }

    /// Armed -> Running (first cycle).
    pub fn start(&mut self) {
        if self.state == ControllerState::Armed {
            self.state = ControllerState::Running;
        }
    }

    /// Latches a fault: -> Faulted.
    pub fn latch(&mut self) {
        if self.state != ControllerState::Stopped {
            self.state = ControllerState::Faulted;
        }
    }

    /// The deliberate reset: Faulted -> Armed, counters cleared. False when not faulted.
    pub fn reset(&mut self) -> bool {
        if self.state != ControllerState::Faulted {
            return false;
        }
        self.axes = [AxisCounters::default(); AXES];
        self.deadline_streak = 0;
        self.state = ControllerState::Armed;
        true
    }

    /// -> Stopped.
    pub fn stop(&mut self) {
        self.state = ControllerState::Stopped;
    }

    /// Checks this cycle's probe readings.
    pub fn check_reading(&mut self, reading: &Reading) -> Option<Fault> {
        if reading.sensor_fault {
            return Some(Fault::ProbeSensorFault);
        }
        for axis in Axis::ALL {
            let i = axis.index();
            let r = &reading.axes[i];
            let c = &mut self.axes[i];
            if !r.fresh {
                c.missing += 1;
                if c.missing >= self.config.probe_stale_cycles {
                    return Some(Fault::ProbeMissing(axis, c.missing));
                }
                continue;
            }
            c.missing = 0;
            let y = r.displacement_m;
            if !y.is_finite() {
                return Some(Fault::ProbeNotFinite(axis));
            }
            if r.device_fault || y.abs() > self.limits[i].probe_range_m {
                return Some(Fault::ProbeOutOfRange(axis, y));
            }
            c.stuck = if y == c.last_value { c.stuck + 1 } else { 0 };
            c.last_value = y;
            if c.stuck >= self.config.probe_stuck_cycles {
                return Some(Fault::ProbeStuck(axis, c.stuck));
            }
        }
        None
    }

    /// Checks the law's outputs: limits active for too long.
    pub fn check_outputs(&mut self, outputs: &[AxisOutput; AXES]) -> Option<Fault> {
        for axis in Axis::ALL {
            let i = axis.index();
            let c = &mut self.axes[i];
            let limited = outputs[i].force_saturated || outputs[i].stroke_limited;
            c.at_limit = if limited { c.at_limit + 1 } else { 0 };
            if c.at_limit >= self.config.limit_exceeded_cycles {
                return Some(Fault::LimitExceeded(axis, c.at_limit));
            }
        }
        None
    }

    /// Checks the tool's vibration while the law drives (`law_drives`; otherwise the running
    /// statistics restart). The dynamic displacement is the reading less a running mean with a
    /// tenth of the window's time constant (so that a change of the static deflection, e.g.
    /// entering the cut, passes quickly); its running RMS above `vibration_limit_m` for a whole
    /// window in a row is a fault: a transient decays below the limit within the window, an
    /// oscillation stays or grows.
    pub fn check_vibration(&mut self, reading: &Reading, law_drives: bool) -> Option<Fault> {
        let limit_m = self.config.vibration_limit_m;
        let window = self.config.vibration_window_cycles.max(1);
        let alpha = 1.0 / f64::from(window);
        let alpha_mean = (10.0 * alpha).min(1.0);
        for axis in Axis::ALL {
            let i = axis.index();
            let v = &mut self.axes[i].vibration;
            let r = &reading.axes[i];
            if !law_drives || limit_m <= 0.0 {
                *v = RunningRms::default();
                continue;
            }
            if !(r.fresh && r.displacement_m.is_finite()) {
                continue;
            }
            v.push(r.displacement_m, alpha_mean, alpha);
            v.above = if v.variance_m2 > limit_m * limit_m {
                v.above + 1
            } else {
                0
            };
            if v.above >= window {
                return Some(Fault::Vibration(axis, v.variance_m2.sqrt(), limit_m));
            }
        }
        None
    }

    /// Checks the schedule: `missed` deadlines after this cycle.
    pub fn check_deadline(&mut self, missed: u64) -> Option<Fault> {
        self.deadline_streak = if missed > 0 {
            self.deadline_streak + 1
        } else {
            0
        };
        (self.deadline_streak >= self.config.missed_deadline_streak)
            .then_some(Fault::DeadlineStreak(self.deadline_streak))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn supervisor(streak: u32, limit_cycles: u32) -> Supervisor {
        let config = SupervisorSettings {
            missed_deadline_streak: streak,
            limit_exceeded_cycles: limit_cycles,
            ..SupervisorSettings::default()
        };
        Supervisor::new(
            config,
            [AxisLimits {
                probe_range_m: 1e-4,
            }; AXES],
        )
    }

    /// A reading with `radial_m` on the radial axis and rest on the tangential.
    fn reading(radial_m: f64) -> Reading {
        let axis = |y| lathe_hal::AxisReading {
            displacement_m: y,
            fresh: true,
            device_fault: false,
        };
        Reading {
            axes: [axis(radial_m), axis(0.0)],
            ..Reading::default()
        }
    }

    /// Cycles until the vibration check faults on `y(k)` (None within `cycles`).
    fn vibration_fault_after(
        y: impl Fn(u64) -> f64,
        law_drives: bool,
        cycles: u64,
    ) -> Option<(u64, Fault)> {
        let mut s = supervisor(3, 4);
        (0..cycles).find_map(|k| {
            s.check_vibration(&reading(y(k)), law_drives)
                .map(|f| (k, f))
        })
    }

    fn sine(amplitude_m: f64) -> impl Fn(u64) -> f64 {
        // 835 Hz at 10 kHz: the tool mode, where a delay makes the loop oscillate.
        move |k| amplitude_m * (2.0 * std::f64::consts::PI * 0.0835 * k as f64).sin()
    }

    #[test]
    fn a_sustained_oscillation_above_the_limit_faults_within_two_windows() {
        // 2 um amplitude = 1.41 um RMS, above the default 1 um.
        let (k, fault) = vibration_fault_after(sine(2e-6), true, 10_000)
            .unwrap_or_else(|| panic!("no fault in 10000 cycles"));
        assert!((1000..2000).contains(&k), "fault after {k} cycles");
        let Fault::Vibration(axis, rms, limit) = fault else {
            panic!("{fault}");
        };
        assert_eq!(axis, Axis::Radial);
        // The running RMS is still rising towards the true 1.41 um when it faults.
        assert!(rms > 1e-6 && rms < 1.42e-6, "RMS {rms}");
        assert_eq!(limit, 1e-6);
        assert_eq!(Fault::Vibration(Axis::Tangential, rms, limit).code(), 211);
    }

    #[test]
    fn vibration_below_the_limit_a_static_step_or_zero_force_never_faults() {
        assert_eq!(vibration_fault_after(sine(1.2e-6), true, 20_000), None);
        // Entering the cut: the static deflection steps by 5 um, three times the passive
        // tool's in the shipped configs (the limit is 1 um RMS; a step passes up to about
        // 7.4 x the limit).
        let step = |k| if k < 3000 { 0.0 } else { -5e-6 };
        assert_eq!(vibration_fault_after(step, true, 20_000), None);
        // With the law not driving (an excitation, zero force), nothing is watched.
        assert_eq!(vibration_fault_after(sine(20e-6), false, 20_000), None);
    }

    #[test]
    fn a_limit_of_zero_turns_the_vibration_check_off() {
        let config = SupervisorSettings {
            vibration_limit_m: 0.0,
            ..SupervisorSettings::default()
        };
        let mut s = Supervisor::new(
            config,
            [AxisLimits {
                probe_range_m: 1e-4,
            }; AXES],
        );
        let y = sine(20e-6);
        assert!((0..20_000).all(|k| s.check_vibration(&reading(y(k)), true).is_none()));
    }

    #[test]
    fn a_deadline_streak_faults_only_when_unbroken() {
        let mut s = supervisor(3, 10);
        assert_eq!(s.check_deadline(1), None);
        assert_eq!(s.check_deadline(5), None);
        assert_eq!(
            s.check_deadline(0),
            None,
            "an on-time cycle breaks the streak"
        );
        assert_eq!(s.check_deadline(1), None);
        assert_eq!(s.check_deadline(1), None);
        assert_eq!(s.check_deadline(1), Some(Fault::DeadlineStreak(3)));
        assert_eq!(Fault::DeadlineStreak(3).code(), 300);
    }

    #[test]
    fn limits_active_too_long_fault_per_axis() {
        let mut s = supervisor(3, 4);
        let mut out = [AxisOutput::default(); AXES];
        out[1].force_saturated = true;
        for _ in 0..3 {
            assert_eq!(s.check_outputs(&out), None);
        }
        assert_eq!(
            s.check_outputs(&out),
            Some(Fault::LimitExceeded(Axis::Tangential, 4))
        );
        out[1].force_saturated = false;
        out[0].stroke_limited = true;
        assert_eq!(
            s.check_outputs(&out),
            None,
            "counters are per axis and restart"
        );
    }

    #[test]
    fn a_sensor_fault_has_its_own_code_naming_both_axes() {
        let mut s = supervisor(3, 4);
        let flagged = lathe_hal::AxisReading {
            displacement_m: 1e-7,
            fresh: true,
            device_fault: true,
        };
        let reading = Reading {
            axes: [flagged; AXES],
            counter: 0,
            sensor_fault: true,
        };
        let fault = s.check_reading(&reading).expect("a fault");
        assert_eq!(fault, Fault::ProbeSensorFault);
        assert_eq!(fault.code(), 140);
        let text = fault.to_string();
        assert!(
            text.contains("radial") && text.contains("tangential"),
            "{text}"
        );
        // A range error on one axis is still that axis's out-of-range fault.
        let reading = Reading {
            axes: [lathe_hal::AxisReading::default(), flagged],
            counter: 0,
            sensor_fault: false,
        };
        let fault = s.check_reading(&reading).expect("a fault");
        assert_eq!(fault.code(), 111);
    }

    #[test]
    fn the_state_machine_latches_and_resets_deliberately() {
        let mut s = supervisor(3, 4);
        assert_eq!(s.state(), ControllerState::Idle);
        assert!(!s.reset(), "nothing to reset");
        s.arm();
        s.start();
        assert!(s.drives());
        s.latch();
        assert_eq!(s.state(), ControllerState::Faulted);
        s.start();
        assert_eq!(
            s.state(),
            ControllerState::Faulted,
            "start does not clear a fault"
        );
        assert!(s.reset());
        assert_eq!(s.state(), ControllerState::Armed);
        s.stop();
        s.latch();
        assert_eq!(s.state(), ControllerState::Stopped, "stopped is final");
    }
}
