//! The fixed-rate control loop: every period, HAL read, supervisor checks, the control law for
//! both axes, HAL write, timing into histograms, telemetry and log events into lock-free rings.
//! Everything it touches is allocated before the first cycle; a cycle never allocates, locks or
//! blocks (tests/realtime_alloc.rs proves the first).

use crate::clock::{Schedule, monotonic_ns, sleep_until_ns};
use crate::histogram::LatencyHistogram;
use crate::law::{AxisOutput, Controller, Demand};
use crate::log_ring::{LogEvent, LogProducer};
use crate::supervisor::{ControllerState, Fault, Supervisor};
use lathe_hal::{AXES, Command, Hal, Reading};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};

/// What one cycle did, handed to the telemetry sink (by reference, nothing copied to the heap).
#[derive(Debug, Clone, Copy)]
pub struct CycleRecord<'a> {
    /// Cycle number from 0.
    pub cycle: u64,
    /// When the cycle woke, CLOCK_MONOTONIC ns.
    pub timestamp_ns: u64,
    /// State after the cycle.
    pub state: ControllerState,
    /// Code of the latched fault (0 none).
    pub fault_code: u32,
    /// Wake time minus deadline, ns.
    pub wake_latency_ns: u64,
    /// Work time of the previous cycle, ns (this one's is not known until it ends).
    pub compute_ns: u64,
    /// Deadlines missed so far.
    pub missed_deadlines: u64,
    /// The probe readings.
    pub reading: &'a Reading,
    /// The law's outputs.
    pub outputs: &'a [AxisOutput; AXES],
    /// The command written.
    pub command: &'a Command,
}

/// Where cycle records go (telemetry). Implementations must not allocate, lock or block.
pub trait TelemetrySink {
    /// One cycle's record.
    fn push(&mut self, record: &CycleRecord<'_>);

    /// A state change outside a cycle (the final Stopped).
    fn state(&mut self, _state: ControllerState, _fault_code: u32) {}
}

/// A sink chosen at run time (the daemon's: telemetry on or off).
impl TelemetrySink for Box<dyn TelemetrySink + Send> {
    fn push(&mut self, record: &CycleRecord<'_>) {
        (**self).push(record);
    }

    fn state(&mut self, state: ControllerState, fault_code: u32) {
        (**self).state(state, fault_code);
    }
}

/// No telemetry.
pub struct NoTelemetry;

impl TelemetrySink for NoTelemetry {
    fn push(&mut self, _record: &CycleRecord<'_>) {}
}

/// State shared with the non-real-time threads, all atomics.
#[derive(Debug, Default)]
pub struct LoopShared {
    /// Set to stop the loop (signal handler, duration, supervisor).
    pub stop: AtomicBool,
    /// Set to ask for a fault reset (SIGUSR1); the loop clears it.
    pub reset_request: AtomicBool,
    /// Cycles completed (the watchdog feeds on its progress).
    pub cycles: AtomicU64,
    /// Current [`ControllerState`] as its number.
    pub state: AtomicU32,
    /// Code of the latched fault, 0 when none.
    pub fault_code: AtomicU32,
    /// Set by the chatter detector's thread when `supervisor.chatter_action` is "fault": 1 +
    /// the index of the axis that chatters; the loop latches [`Fault::Chatter`] and clears it.
    pub chatter_fault: AtomicU32,
}

/// What the loop saw of one axis while it drove the actuators (running, output enabled):
/// the probe's readings and the force commanded. Constant-time updates, no allocation.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AxisStats {
    /// Readings used (fresh, finite).
    pub readings: u64,
    /// Running mean of the reading, m (Welford).
    pub mean_m: f64,
    /// Running sum of squared deviations, m^2 (Welford).
    m2: f64,
    /// Cycles the force was commanded in.
    pub commands: u64,
    /// Sum of the squared forces commanded, N^2.
    force_sum_sq_n2: f64,
    /// Largest force magnitude commanded, N.
    pub force_peak_n: f64,
    /// Cycles the force limit or the stroke guard clipped the command.
    pub saturated: u64,
}

impl AxisStats {
    fn record(&mut self, out: &AxisOutput) {
        if out.measurement_used {
            self.readings += 1;
            let delta = out.measured_m - self.mean_m;
            self.mean_m += delta / self.readings as f64;
            self.m2 += delta * (out.measured_m - self.mean_m);
        }
        self.commands += 1;
        self.force_sum_sq_n2 += out.force_applied_n * out.force_applied_n;
        self.force_peak_n = self.force_peak_n.max(out.force_applied_n.abs());
        self.saturated += u64::from(out.force_saturated || out.stroke_limited);
    }

    /// RMS of the readings about their mean (the dynamic displacement the probe saw), m.
    pub fn displacement_rms_m(&self) -> f64 {
        if self.readings > 1 {
            (self.m2 / self.readings as f64).sqrt()
        } else {
            0.0
        }
    }

    /// RMS of the force commanded, N.
    pub fn force_rms_n(&self) -> f64 {
        if self.commands > 0 {
            (self.force_sum_sq_n2 / self.commands as f64).sqrt()
        } else {
            0.0
        }
    }

    /// Share of the commands clipped by the force limit or the stroke guard.
    pub fn saturated_fraction(&self) -> f64 {
        if self.commands > 0 {
            self.saturated as f64 / self.commands as f64
        } else {
            0.0
        }
    }
}

/// Timing statistics of a run.
#[derive(Debug, Clone, Default)]
pub struct LoopStats {
    /// Cycles run.
    pub cycles: u64,
    /// Deadlines missed (skipped).
    pub missed_deadlines: u64,
    /// Wake latency (wake time minus deadline).
    pub wake_latency: LatencyHistogram,
    /// Work time from wake to the end of the write.
    pub compute_time: LatencyHistogram,
    /// Sampling instant to the command on its way, per cycle, where the HAL measures it (the
    /// CAN backend: from the kernel's receive timestamp of the TPDO, or the SYNC, to the RPDO).
    pub sample_to_command: LatencyHistogram,
    /// Every fault latched, with its cycle.
    pub faults: Vec<(u64, Fault)>,
    /// The last command written.
    pub last_command: Command,
    /// The state when the stop came (Faulted if a fault was still latched).
    pub state_at_stop: Option<ControllerState>,
    /// Per axis, while the loop drove the actuators.
    pub axes: [AxisStats; AXES],
}

/// The loop and everything it owns.
pub struct ControlLoop<H: Hal, T: TelemetrySink> {
    hal: H,
    controller: Controller,
    supervisor: Supervisor,
    telemetry: T,
    log: LogProducer,
    shared: Arc<LoopShared>,
    period_ns: u64,
    stats: LoopStats,
    reading: Reading,
    outputs: [AxisOutput; AXES],
    last_compute_ns: u64,
    fault_code: u32,
    output_enabled: bool,
    excitation: Option<Excitation>,
}

/// Forces played open loop instead of the law's (commissioning): one sample per cycle while
/// the loop drives, then zero. Allocated before the loop.
#[derive(Debug, Clone, Default)]
pub struct Excitation {
    samples: Vec<[f64; AXES]>,
    next: usize,
}

impl Excitation {
    /// Plays `samples`, one per cycle.
    pub fn new(samples: Vec<[f64; AXES]>) -> Self {
        Self { samples, next: 0 }
    }

    /// Samples played so far.
    pub fn played(&self) -> usize {
        self.next
    }

    /// Whether every sample was played.
    pub fn done(&self) -> bool {
        self.next >= self.samples.len()
    }

    fn next_demands(&mut self) -> [Demand; AXES] {
        match self.samples.get(self.next) {
            Some(s) => {
                self.next += 1;
                s.map(Demand::Force)
            }
            None => [Demand::Zero; AXES],
        }
    }
}

impl<H: Hal, T: TelemetrySink> ControlLoop<H, T> {
    /// A loop at `period_ns` over an activated `hal`. `max_faults` bounds the fault list (it is
    /// allocated here).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        hal: H,
        controller: Controller,
        mut supervisor: Supervisor,
        telemetry: T,
        log: LogProducer,
        shared: Arc<LoopShared>,
        period_ns: u64,
        max_faults: usize,
    ) -> Self {
        supervisor.arm();
        let stats = LoopStats {
            faults: Vec::with_capacity(max_faults),
            ..LoopStats::default()
        };
        shared
            .state
            .store(supervisor.state() as u32, Ordering::Release);
        Self {
            hal,
            controller,
            supervisor,
            telemetry,
            log,
            shared,
            period_ns,
            stats,
            reading: Reading::default(),
            outputs: [AxisOutput::default(); AXES],
            last_compute_ns: 0,
            fault_code: 0,
            output_enabled: true,
            excitation: None,
        }
    }

    /// Plays `excitation` open loop instead of the law (the supervisor, the force limit and
    /// the stroke guard still act; a fault ends it with zero force).
    pub fn set_excitation(&mut self, excitation: Excitation) {
        self.excitation = Some(excitation);
    }

    /// The excitation being played, if any.
    pub fn excitation(&self) -> Option<&Excitation> {
        self.excitation.as_ref()
    }

    /// With `false`, the loop observes only: it reads, checks and estimates as usual but
    /// commands zero force with the amplifiers disabled (the passive tool, for a baseline
    /// record). The default is `true`.
    pub fn set_output_enabled(&mut self, enabled: bool) {
        self.output_enabled = enabled;
    }

    /// Runs until `shared.stop` is set or `max_cycles` cycles have run; then writes zero force,
    /// calls `safe_stop` and returns the HAL and the statistics.
    pub fn run(self, max_cycles: Option<u64>) -> (H, LoopStats) {
        let ((hal, _), stats) = self.run_with_sink(max_cycles);
        (hal, stats)
    }

    /// [`ControlLoop::run`], giving the telemetry sink back too (a recorder's record).
    pub fn run_with_sink(mut self, max_cycles: Option<u64>) -> ((H, T), LoopStats) {
        let mut schedule = Schedule::new(monotonic_ns(), self.period_ns);
        // A device-paced HAL (the probe-timed CAN cycle) waits in `read` for the device's own
        // sample: the loop follows its clock, not one of its own.
        let paced = self.hal.device_paced();
        while !self.shared.stop.load(Ordering::Acquire)
            && max_cycles.is_none_or(|m| self.stats.cycles < m)
        {
            if paced {
                let wake = monotonic_ns();
                self.cycle(wake, 0);
                let end = monotonic_ns();
                self.last_compute_ns = end - wake;
                self.stats.compute_time.record(self.last_compute_ns);
                // Paced by the device, the deadline is its next sample: a command that went
                // out more than a period after its own sample was late (this thread was
                // preempted, or read a TPDO that had waited in the socket).
                let late_ns = self
                    .hal
                    .sample_to_command_ns()
                    .map_or(0, |ns| ns.saturating_sub(self.period_ns));
                self.account_deadlines(u64::from(late_ns > 0), late_ns);
                continue;
            }
            let deadline = schedule.deadline_ns();
            sleep_until_ns(deadline);
            let wake = monotonic_ns();
            self.cycle(wake, wake.saturating_sub(deadline));
            let end = monotonic_ns();
            self.last_compute_ns = end - wake;
            self.stats.compute_time.record(self.last_compute_ns);
            let missed = schedule.advance(end);
            // The cycle should have ended by the deadline after the one it woke for.
            let late_ns = end.saturating_sub(
                schedule
                    .deadline_ns()
                    .saturating_sub(missed * self.period_ns),
            );
            self.account_deadlines(missed, late_ns);
        }
        self.finish()
    }

    /// One cycle's work at `wake_ns` (public so that tests can drive it without the clock).
    pub fn cycle(&mut self, wake_ns: u64, wake_latency_ns: u64) {
        let cycle = self.stats.cycles;
        self.stats.wake_latency.record(wake_latency_ns);
        self.honour_reset(cycle);
        if self.supervisor.state() == ControllerState::Armed {
            self.supervisor.start();
            self.log.push(LogEvent::State {
                cycle,
                to: ControllerState::Running,
            });
        }
        let fault = match self.hal.read(&mut self.reading) {
            Ok(()) => self.supervisor.check_reading(&self.reading),
            Err(e) => Some(Fault::HalRead(e)),
        };
        let mut fault = fault.filter(|_| self.supervisor.drives());
        let enabled = self.supervisor.drives() && fault.is_none() && self.output_enabled;
        let demands = match (&mut self.excitation, enabled) {
            (Some(e), true) => e.next_demands(),
            (None, true) => [Demand::Law; AXES],
            (_, false) => [Demand::Zero; AXES],
        };
        self.controller
            .tick_with(&self.reading, demands, &mut self.outputs);
        if enabled {
            fault = self.supervisor.check_outputs(&self.outputs);
            for (stats, out) in self.stats.axes.iter_mut().zip(&self.outputs) {
                stats.record(out);
            }
        }
        // Only the law's own loop is watched for vibration: an excitation moves the tool on
        // purpose, and with zero force the vibration is the machine's, not the loop's.
        let law_drives = enabled && demands.iter().all(|d| *d == Demand::Law);
        fault = fault.or_else(|| self.supervisor.check_vibration(&self.reading, law_drives));
        fault = fault.or_else(|| self.chatter_fault().filter(|_| self.supervisor.drives()));
        let command = if enabled && fault.is_none() {
            Command {
                force_n: [
                    self.outputs[0].force_applied_n,
                    self.outputs[1].force_applied_n,
                ],
                enable: true,
            }
        } else {
            Command::ZERO
        };
        match self.hal.write(&command) {
            Ok(()) => {
                if let Some(ns) = self.hal.sample_to_command_ns() {
                    self.stats.sample_to_command.record(ns);
                }
            }
            Err(e) => {
                fault = fault.or(Some(Fault::HalWrite(e)).filter(|_| self.supervisor.drives()));
            }
        }
        self.stats.last_command = command;
        if let Some(f) = fault {
            self.latch(cycle, f);
        }
        self.telemetry.push(&CycleRecord {
            cycle,
            timestamp_ns: wake_ns,
            state: self.supervisor.state(),
            fault_code: self.fault_code,
            wake_latency_ns,
            compute_ns: self.last_compute_ns,
            missed_deadlines: self.stats.missed_deadlines,
            reading: &self.reading,
            outputs: &self.outputs,
            command: &command,
        });
        self.stats.cycles += 1;
        self.shared
            .cycles
            .store(self.stats.cycles, Ordering::Release);
    }

    fn latch(&mut self, cycle: u64, fault: Fault) {
        // Zero force now: the write above already sent zero if the fault came before it; for a
        // write error, make sure.
        let _ = self.hal.safe_stop();
        self.supervisor.latch();
        self.fault_code = fault.code();
        self.shared
            .fault_code
            .store(self.fault_code, Ordering::Release);
        self.shared
            .state
            .store(ControllerState::Faulted as u32, Ordering::Release);
        if self.stats.faults.len() < self.stats.faults.capacity() {
            self.stats.faults.push((cycle, fault.clone()));
        }
        self.log.push(LogEvent::Fault { cycle, fault });
    }

    /// The chatter fault the detector's thread asked for, if any (once).
    fn chatter_fault(&self) -> Option<Fault> {
        let axis = self.shared.chatter_fault.swap(0, Ordering::AcqRel);
        lathe_hal::Axis::ALL
            .get(usize::try_from(axis).ok()?.checked_sub(1)?)
            .map(|a| Fault::Chatter(*a))
    }

    fn honour_reset(&mut self, cycle: u64) {
        if !self.shared.reset_request.swap(false, Ordering::AcqRel) {
            return;
        }
        let done = self.supervisor.reset();
        if done {
            self.controller.reset();
            self.fault_code = 0;
            self.shared.fault_code.store(0, Ordering::Release);
        }
        self.shared
            .state
            .store(self.supervisor.state() as u32, Ordering::Release);
        self.log.push(LogEvent::Reset { cycle, done });
    }

    fn account_deadlines(&mut self, missed: u64, late_ns: u64) {
        if missed > 0 {
            self.stats.missed_deadlines += missed;
            self.log.push(LogEvent::Missed {
                cycle: self.stats.cycles,
                missed,
                late_ns,
            });
        }
        if let Some(f) = self
            .supervisor
            .check_deadline(missed)
            .filter(|_| self.supervisor.drives())
        {
            self.latch(self.stats.cycles, f);
        }
        self.shared
            .state
            .store(self.supervisor.state() as u32, Ordering::Release);
    }

    /// Ends a loop driven by hand with [`ControlLoop::cycle`] as [`ControlLoop::run`] ends:
    /// last write zero force, `safe_stop`, state Stopped; returns the HAL and the statistics.
    pub fn stop(self) -> (H, LoopStats) {
        let ((hal, _), stats) = self.finish();
        (hal, stats)
    }

    /// [`ControlLoop::stop`], giving the telemetry sink back too.
    pub fn stop_with_sink(self) -> ((H, T), LoopStats) {
        self.finish()
    }

    /// The graceful end: last write zero force, `safe_stop`, state Stopped.
    fn finish(mut self) -> ((H, T), LoopStats) {
        let _ = self.hal.write(&Command::ZERO);
        let _ = self.hal.safe_stop();
        self.stats.last_command = Command::ZERO;
        self.stats.state_at_stop = Some(self.supervisor.state());
        self.supervisor.stop();
        self.shared
            .state
            .store(ControllerState::Stopped as u32, Ordering::Release);
        self.log.push(LogEvent::State {
            cycle: self.stats.cycles,
            to: ControllerState::Stopped,
        });
        ((self.hal, self.telemetry), self.stats)
    }

    /// The HAL's lifecycle step from inactive to active (ros2_control's `on_activate`): the
    /// devices start and the first safe command goes out. Called on the thread that runs the
    /// loop, after its real-time set-up and just before [`ControlLoop::run`], so that nothing
    /// the devices send in between (the probe streams from its start) waits for a thread that
    /// is still locking memory, and a daemon that refuses to run never starts them.
    pub fn activate(&mut self) -> Result<(), lathe_hal::SetupError> {
        self.hal.activate()
    }

    /// Gives the HAL back without running (the daemon refused to start the loop).
    pub fn into_hal(self) -> H {
        self.hal
    }

    /// The supervisor's state.
    pub fn state(&self) -> ControllerState {
        self.supervisor.state()
    }

    /// The statistics so far.
    pub fn stats(&self) -> &LoopStats {
        &self.stats
    }

    /// The HAL (tests).
    pub fn hal(&self) -> &H {
        &self.hal
    }

    /// This cycle's law outputs.
    pub fn outputs(&self) -> &[AxisOutput; AXES] {
        &self.outputs
    }

    /// This cycle's probe readings.
    pub fn reading(&self) -> &Reading {
        &self.reading
    }
}
