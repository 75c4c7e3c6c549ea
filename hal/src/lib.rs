//! lathe-hal: the hardware boundary of lathe-avc.
//!
//! The control thread talks to the machine only through the [`Hal`] trait. Its lifecycle follows
//! ros2_control's hardware interface: [`Hal::configure`] (open devices, allocate), then
//! [`Hal::activate`] (arm), then cyclic [`Hal::read`] / [`Hal::write`] from the real-time loop,
//! then [`Hal::safe_stop`] and [`Hal::deactivate`].
//!
//! As in LinuxCNC's HAL, the line between real-time and the rest is explicit: `read`, `write` and
//! `safe_stop` run on the control thread and must not allocate, lock or block (beyond a bounded
//! wait for a frame that is due); `configure`, `activate` and `deactivate` run outside the loop
//! and may do anything.
//!
//! Backends:
//! - [`sim`]: the simulated lathe plant, advanced one control tick per `write`.
//! - [`can`]: the CAN protocol (frame codec, bus budget) for the actuator amplifiers and probes,
//!   and [`can::SocketCanHal`], the backend on a Linux SocketCAN interface.
//!
//! Errors are split by where they happen: the real-time calls return [`RtError`] (`Copy`, no
//! heap; a backend's own faults in [`RtError::Backend`], a [`BackendFault`]), the others
//! [`SetupError`] (text naming the device, file or key). Both have an [`ErrorKind`]. After a
//! run a backend may report its own counters as [`BackendStats`]. The trait and its errors name
//! no backend: each backend's types stay in its own module.
#![warn(missing_docs)]

pub mod can;
mod error;
pub mod sim;

pub use error::{BackendFault, ErrorKind, FaultClass, HalCall, RtError, SetupError};

use std::fmt;

/// Number of controlled axes: radial (x, depth of cut) and tangential (y).
pub const AXES: usize = 2;

/// The tool holder's axes, in the order of every per-axis array.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Axis {
    /// x: the depth-of-cut direction.
    Radial = 0,
    /// y: the cutting-speed direction.
    Tangential = 1,
}

impl Axis {
    /// Both axes, in index order.
    pub const ALL: [Axis; AXES] = [Axis::Radial, Axis::Tangential];

    /// The axis's name as used in configuration keys and reports.
    pub const fn name(self) -> &'static str {
        match self {
            Axis::Radial => "radial",
            Axis::Tangential => "tangential",
        }
    }

    /// Index into per-axis arrays.
    pub const fn index(self) -> usize {
        self as usize
    }
}

impl fmt::Display for Axis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One axis's probe reading.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisReading {
    /// Tool displacement from its nominal position, m (positive into the workpiece).
    pub displacement_m: f64,
    /// False when no new reading arrived this cycle (the value is then the previous one).
    pub fresh: bool,
    /// The device reports the reading out of its measuring range or a sensor fault.
    pub device_fault: bool,
}

/// What one `read` returns: both axes' probe readings.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reading {
    /// Per axis, indexed by [`Axis::index`].
    pub axes: [AxisReading; AXES],
    /// The device's rolling counter of this reading (a stuck counter means a stuck probe).
    pub counter: u32,
    /// The device reports a sensor fault that invalidates both axes' values at once (the CAN
    /// probe's status bit 6); each axis's `device_fault` is set too.
    pub sensor_fault: bool,
}

/// What one `write` sends: both actuators' force commands.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// Actuator force per axis, N (positive pushes the tool into the workpiece).
    pub force_n: [f64; AXES],
    /// The amplifiers' enable bit; false commands zero force whatever `force_n` says.
    pub enable: bool,
}

impl Command {
    /// Zero force, amplifiers disabled: the safe command.
    pub const ZERO: Command = Command {
        force_n: [0.0; AXES],
        enable: false,
    };
}

/// Where a backend is in its lifecycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lifecycle {
    /// Constructed, nothing opened.
    Unconfigured,
    /// Devices open, not armed.
    Inactive,
    /// Armed: `read` and `write` may be called.
    Active,
}

impl Lifecycle {
    /// `Ok` when the backend is in `expected`, else the error naming `call` and the state.
    pub fn require(self, call: HalCall, expected: Lifecycle) -> Result<(), RtError> {
        if self == expected {
            Ok(())
        } else {
            Err(RtError::Lifecycle { call, state: self })
        }
    }
}

/// The hardware interface the control thread drives.
pub trait Hal {
    /// A short name for logs ("sim", "socketcan").
    fn name(&self) -> &'static str;

    /// Non-real-time: open devices, allocate buffers, check the devices are there.
    fn configure(&mut self) -> Result<(), SetupError>;

    /// Non-real-time: arm the hardware (start the nodes, enable the amplifiers at zero force).
    fn activate(&mut self) -> Result<(), SetupError>;

    /// Real-time: the probe readings of this cycle. Never allocates or blocks (a backend may wait
    /// a bounded time for a reading that is due).
    fn read(&mut self, out: &mut Reading) -> Result<(), RtError>;

    /// Real-time: the actuator commands of this cycle. Never allocates or blocks.
    fn write(&mut self, command: &Command) -> Result<(), RtError>;

    /// Real-time and idempotent: actuators to zero force, amplifiers disabled. Callable in any
    /// state; called on every fault and at every stop.
    fn safe_stop(&mut self) -> Result<(), RtError>;

    /// Non-real-time: disarm and close.
    fn deactivate(&mut self) -> Result<(), SetupError>;

    /// Whether `read` waits for the device's own sampling clock (a probe-timed CAN cycle): the
    /// control loop then runs each cycle as soon as the last one ended, locked to the device's
    /// period, instead of sleeping to its own deadlines.
    fn device_paced(&self) -> bool {
        false
    }

    /// The time from this cycle's sampling instant to its command going out, measured by the
    /// last `write`, ns (`None` where the backend cannot tell: no timestamps, or no sample).
    fn sample_to_command_ns(&self) -> Option<u64> {
        None
    }

    /// Non-real-time (after the loop; may allocate): the backend's own counters for the run
    /// summary (the CAN session's frames and probe-clock figures); `None` for a backend
    /// without any.
    fn backend_stats(&self) -> Option<BackendStats> {
        None
    }
}

/// One figure of a backend's counters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(untagged)]
pub enum StatValue {
    /// A count.
    Count(u64),
    /// A measured value.
    Real(f64),
}

/// A backend's counters after a run: the name the run summary files them under and the
/// figures, in order. Built after the loop, never on the real-time path.
#[derive(Debug, Clone, PartialEq)]
pub struct BackendStats {
    /// The summary's key for them ("can_session").
    pub section: &'static str,
    /// Name and value of each figure.
    pub figures: Vec<(&'static str, StatValue)>,
}

/// `{"<section>": {"<figure>": value, ...}}`: flattened into the run summary.
impl serde::Serialize for BackendStats {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        struct Figures<'a>(&'a [(&'static str, StatValue)]);
        impl serde::Serialize for Figures<'_> {
            fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                let mut map = serializer.serialize_map(Some(self.0.len()))?;
                for (name, value) in self.0 {
                    map.serialize_entry(name, value)?;
                }
                map.end()
            }
        }
        let mut map = serializer.serialize_map(Some(1))?;
        map.serialize_entry(self.section, &Figures(&self.figures))?;
        map.end()
    }
}

/// A boxed backend is a backend (the daemon picks one at run time).
impl<H: Hal + ?Sized> Hal for Box<H> {
    fn name(&self) -> &'static str {
        (**self).name()
    }
    fn configure(&mut self) -> Result<(), SetupError> {
        (**self).configure()
    }
    fn activate(&mut self) -> Result<(), SetupError> {
        (**self).activate()
    }
    #[inline]
    fn read(&mut self, out: &mut Reading) -> Result<(), RtError> {
        (**self).read(out)
    }
    #[inline]
    fn write(&mut self, command: &Command) -> Result<(), RtError> {
        (**self).write(command)
    }
    fn safe_stop(&mut self) -> Result<(), RtError> {
        (**self).safe_stop()
    }
    fn deactivate(&mut self) -> Result<(), SetupError> {
        (**self).deactivate()
    }
    fn device_paced(&self) -> bool {
        (**self).device_paced()
    }
    #[inline]
    fn sample_to_command_ns(&self) -> Option<u64> {
        (**self).sample_to_command_ns()
    }
    fn backend_stats(&self) -> Option<BackendStats> {
        (**self).backend_stats()
    }
}
