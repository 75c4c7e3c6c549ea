//! The simulated lathe: a [`Hal`] backend over the truth plant, advanced one tick per `write`
//! (in lockstep with whatever loop drives it: the real-time daemon or the faster-than-real-time
//! study), with fault injection for tests. `read` samples the tool at the tick's start; the
//! command `write` takes acts the truth's actuation delay later, at its exact instant.

mod cut;
mod exact;
mod plant;
mod spec;
mod spindle;

pub use exact::step as exact_step;
pub use plant::{AxisTruth, MAX_FORCE_STATES, SimPlant};
pub use spec::{
    AxisPlantSpec, DepthRamp, ForceModelSpec, MAX_STRUCTURE_STATES, MicrohardnessSpec, ModeSpec,
    ProbeSpec, RegenerationSpec, STRUCTURE_INPUTS, SimPlantSpec, SpindleOrderSpec, SpindleWander,
    StructureSpec,
};
pub use spindle::WANDER_BOUND_RMS;

use crate::{AXES, Axis, Command, Hal, HalCall, Lifecycle, Reading, RtError, SetupError};

/// A fault the simulated devices can be told to show, from a given cycle on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SimFault {
    /// The probe stops sending: readings are not fresh.
    Dropout(Axis),
    /// The probe sends NaN.
    NotANumber(Axis),
    /// The probe repeats its last value.
    Stuck(Axis),
    /// The probe reads twice its range.
    OverRange(Axis),
    /// `read` fails with an I/O error.
    ReadError,
}

/// A fault and the cycles (counts of `read` calls, from 0) it shows in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScheduledFault {
    /// First cycle showing the fault.
    pub from_cycle: u64,
    /// First cycle no longer showing it (None: for ever).
    pub until_cycle: Option<u64>,
    /// The fault.
    pub fault: SimFault,
}

impl ScheduledFault {
    /// A fault from `from_cycle` on, for ever.
    pub fn from(from_cycle: u64, fault: SimFault) -> Self {
        Self {
            from_cycle,
            until_cycle: None,
            fault,
        }
    }

    fn active(&self, cycle: u64) -> bool {
        cycle >= self.from_cycle && self.until_cycle.is_none_or(|end| cycle < end)
    }
}

/// The simulated backend.
#[derive(Debug)]
pub struct SimHal {
    plant: SimPlant,
    state: Lifecycle,
    faults: Vec<ScheduledFault>,
    cycle: u64,
    last_reading: Reading,
    last_command: Command,
}

impl SimHal {
    /// A backend over a fresh plant built from `spec`, with `faults` scheduled (may be empty).
    pub fn new(spec: SimPlantSpec, mut faults: Vec<ScheduledFault>) -> Self {
        faults.sort_by_key(|f| f.from_cycle);
        Self {
            plant: SimPlant::new(spec),
            state: Lifecycle::Unconfigured,
            faults,
            cycle: 0,
            last_reading: Reading::default(),
            last_command: Command::ZERO,
        }
    }

    /// The truth plant (for studies and tests).
    pub fn plant(&self) -> &SimPlant {
        &self.plant
    }

    /// The last command written (after `safe_stop`, the zero command).
    pub fn last_command(&self) -> Command {
        self.last_command
    }

    /// Schedules `force` at this tick's sampling instant plus the actuation delay.
    fn schedule(&mut self, force: [f64; AXES]) {
        let at_s = self.plant.time_s() + self.plant.spec().actuation_delay_s;
        self.plant.schedule_force(at_s, force);
    }

    /// Applies the faults active at this cycle to a fresh reading.
    fn inject(&self, reading: &mut Reading) -> Result<(), RtError> {
        for f in self
            .faults
            .iter()
            .take_while(|f| f.from_cycle <= self.cycle)
            .filter(|f| f.active(self.cycle))
        {
            match f.fault {
                SimFault::Dropout(axis) => {
                    reading.axes[axis.index()] = self.last_reading.axes[axis.index()];
                    reading.axes[axis.index()].fresh = false;
                }
                SimFault::NotANumber(axis) => reading.axes[axis.index()].displacement_m = f64::NAN,
                SimFault::Stuck(axis) => {
                    reading.axes[axis.index()].displacement_m =
                        self.last_reading.axes[axis.index()].displacement_m;
                }
                SimFault::OverRange(axis) => {
                    let range = self.plant.spec().axes[axis.index()].probe.range_m;
                    reading.axes[axis.index()].displacement_m = 2.0 * range;
                    reading.axes[axis.index()].device_fault = true;
                }
                SimFault::ReadError => return Err(RtError::Io { errno: libc::EIO }),
            }
        }
        Ok(())
    }
}

impl Hal for SimHal {
    fn name(&self) -> &'static str {
        "sim"
    }

    fn configure(&mut self) -> Result<(), SetupError> {
        self.state
            .require(HalCall::Configure, Lifecycle::Unconfigured)?;
        self.state = Lifecycle::Inactive;
        Ok(())
    }

    fn activate(&mut self) -> Result<(), SetupError> {
        self.state.require(HalCall::Activate, Lifecycle::Inactive)?;
        self.state = Lifecycle::Active;
        Ok(())
    }

    fn read(&mut self, out: &mut Reading) -> Result<(), RtError> {
        self.state.require(HalCall::Read, Lifecycle::Active)?;
        let mut reading = Reading {
            axes: std::array::from_fn(|i| self.plant.probe(i)),
            counter: self.cycle as u32,
            sensor_fault: false,
        };
        let injected = self.inject(&mut reading);
        self.cycle += 1;
        injected?;
        self.last_reading = reading;
        *out = reading;
        Ok(())
    }

    fn write(&mut self, command: &Command) -> Result<(), RtError> {
        self.state.require(HalCall::Write, Lifecycle::Active)?;
        let force: [f64; AXES] = if command.enable {
            command.force_n
        } else {
            [0.0; AXES]
        };
        self.last_command = *command;
        // The command acts the truth's actuation delay after this tick's sampling instant,
        // exactly, between truth steps if need be; then the plant runs to the next sample.
        self.schedule(force);
        self.plant.advance();
        Ok(())
    }

    fn safe_stop(&mut self) -> Result<(), RtError> {
        self.last_command = Command::ZERO;
        if self.state == Lifecycle::Active {
            self.schedule([0.0; AXES]);
        }
        Ok(())
    }

    fn deactivate(&mut self) -> Result<(), SetupError> {
        self.last_command = Command::ZERO;
        self.state = Lifecycle::Inactive;
        Ok(())
    }
}
