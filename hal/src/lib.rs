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

pub mod can;
pub mod sim;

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
    pub fn require(self, call: &'static str, expected: Lifecycle) -> Result<(), HalError> {
        if self == expected {
            Ok(())
        } else {
            Err(HalError::Lifecycle { call, state: self })
        }
    }
}

/// An error from the hardware. Every variant is `Copy` data (no heap), so the real-time path can
/// return one without allocating; `Setup` (with text) only comes from the non-real-time calls.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HalError {
    /// A call that the lifecycle state does not allow.
    #[error("{call} is not allowed in the {state:?} state")]
    Lifecycle {
        /// The call made.
        call: &'static str,
        /// The state the backend was in.
        state: Lifecycle,
    },
    /// The probe's reading for this cycle did not arrive within the bounded wait.
    #[error("no probe reading within {waited_us} us")]
    ProbeTimeout {
        /// How long `read` waited, us.
        waited_us: u32,
    },
    /// The device's counter did not advance (stale data) or jumped.
    #[error("probe counter {got} where {expected} was expected")]
    Counter {
        /// The counter expected.
        expected: u32,
        /// The counter received.
        got: u32,
    },
    /// A node stopped sending heartbeats.
    #[error("heartbeat of node {node_id:#04x} lost ({silent_ms} ms silent)")]
    HeartbeatLost {
        /// The node.
        node_id: u8,
        /// How long it has been silent, ms.
        silent_ms: u32,
    },
    /// The node reported an emergency.
    #[error("EMCY from node {node_id:#04x}: error code {code:#06x}, register {register:#04x}")]
    Emergency {
        /// The node.
        node_id: u8,
        /// CiA 301 error code.
        code: u16,
        /// Error register.
        register: u8,
    },
    /// The bus reported an error (error passive, bus off, ...).
    #[error("CAN bus error: {0}")]
    Bus(BusFault),
    /// The write queue is full (ENOBUFS): the frame (SYNC in `read`, the command in `write`)
    /// was not sent.
    #[error("CAN transmit queue full (ENOBUFS): this cycle's frame was not sent")]
    TxQueueFull,
    /// A node's heartbeat reports it left the operational state (it rebooted, or something
    /// stopped it): its process data are no longer to be trusted.
    #[error(
        "node {node_id:#04x} is no longer operational: its heartbeat reports NMT state {state:#04x}"
    )]
    NodeState {
        /// The node.
        node_id: u8,
        /// The NMT state byte of its heartbeat (0x00 boot-up, 0x04 stopped, 0x7f pre-operational).
        state: u8,
    },
    /// The command cannot be put on the wire (a force is NaN); a zero-force, disabled command
    /// was sent instead.
    #[error("force command of axis {axis} is not a number: sent zero force, amplifier disabled")]
    InvalidCommand {
        /// Axis index (0 radial, 1 tangential).
        axis: u8,
    },
    /// A frame arrived that cannot be decoded.
    #[error("undecodable frame id {id:#05x}")]
    Decode {
        /// The CAN identifier.
        id: u32,
    },
    /// A probe sample arrived that no SYNC of this daemon awaited: a second producer of the
    /// probe's TPDO on the bus (a spoofing node, or the probe answering someone else's SYNC).
    #[error(
        "probe TPDO (counter {counter}) outside its window: no SYNC of this daemon awaited it (a second TPDO producer, or another SYNC source, on the bus)"
    )]
    TpdoOutsideWindow {
        /// The counter the unexpected TPDO carried.
        counter: u8,
    },
    /// A frame only the master sends (SYNC, RPDO, NMT) arrived that this daemon did not send:
    /// another master (a second daemon, a tool) is on the bus and drives the nodes too.
    #[error(
        "{frame} (COB-ID {id:#05x}) on the bus that this daemon did not send: another master is driving the nodes"
    )]
    ForeignMaster {
        /// What kind of frame it was.
        frame: MasterFrame,
        /// Its identifier.
        id: u16,
    },
    /// Probe-timed cycle: a TPDO came earlier than `can.probe_early_fraction` of the period
    /// before it was due (a second producer, or the probe's clock jumped).
    #[error(
        "probe TPDO (counter {counter}) {early_us} us before it was due: early beyond can.probe_early_fraction (a second TPDO producer, or the probe's clock jumped)"
    )]
    TpdoEarly {
        /// The counter the early TPDO carried.
        counter: u8,
        /// How early, us.
        early_us: u32,
    },
    /// Probe-timed cycle: a second TPDO with the counter of the sample already taken.
    #[error("probe TPDO counter {counter} came twice: a duplicated sample")]
    TpdoDuplicate {
        /// The repeated counter.
        counter: u8,
    },
    /// Probe-timed cycle: `can.probe_lost_cycles` cycles in a row without a TPDO in its window.
    #[error(
        "probe clock lost: no TPDO within its window for {missed} cycles in a row (can.probe_lost_cycles)"
    )]
    ProbeClockLost {
        /// Missed cycles in a row.
        missed: u32,
    },
    /// Probe-timed cycle: the probe's period differs from the loop period by more than
    /// `can.probe_drift_tolerance_ppm`.
    #[error(
        "probe clock drift {drift_ppm} ppm beyond the tolerance of {tolerance_ppm} ppm (can.probe_drift_tolerance_ppm): the probe's period is not the loop's"
    )]
    ProbeClockDrift {
        /// Measured (probe period / loop period - 1), ppm.
        drift_ppm: i32,
        /// The configured tolerance, ppm.
        tolerance_ppm: u32,
    },
    /// An operating-system error (errno).
    #[error("device I/O error: errno {errno}")]
    Io {
        /// The errno value.
        errno: i32,
    },
    /// A problem found while configuring or activating (non-real-time; carries text).
    #[error("{0}")]
    Setup(String),
}

/// The frames only a bus master sends (what [`HalError::ForeignMaster`] saw).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MasterFrame {
    /// SYNC.
    Sync,
    /// The amplifier's RPDO (force command).
    Rpdo,
    /// An NMT command.
    Nmt,
    /// A probe TPDO before this daemon sent any SYNC: the probe answers another master's.
    SyncAnswer,
}

impl fmt::Display for MasterFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            MasterFrame::Sync => "a SYNC",
            MasterFrame::Rpdo => "an RPDO (force command)",
            MasterFrame::Nmt => "an NMT command",
            MasterFrame::SyncAnswer => "a probe TPDO answering a SYNC",
        })
    }
}

/// Bus-level faults a CAN controller reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BusFault {
    /// The controller went error passive.
    ErrorPassive,
    /// The controller went bus off.
    BusOff,
    /// The controller's receive or transmit buffer overflowed: frames were lost.
    Overflow,
    /// A frame could not be transmitted in time (the driver's TX timeout).
    TxTimeout,
    /// Another controller error (the raw error class bits).
    Other(u32),
}

impl fmt::Display for BusFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BusFault::ErrorPassive => f.write_str("error passive"),
            BusFault::BusOff => f.write_str("bus off"),
            BusFault::Overflow => f.write_str("controller buffer overflow (frames lost)"),
            BusFault::TxTimeout => f.write_str("transmit timeout"),
            BusFault::Other(bits) => write!(f, "controller error class {bits:#x}"),
        }
    }
}

/// The hardware interface the control thread drives.
pub trait Hal {
    /// A short name for logs ("sim", "socketcan").
    fn name(&self) -> &'static str;

    /// Non-real-time: open devices, allocate buffers, check the devices are there.
    fn configure(&mut self) -> Result<(), HalError>;

    /// Non-real-time: arm the hardware (start the nodes, enable the amplifiers at zero force).
    fn activate(&mut self) -> Result<(), HalError>;

    /// Real-time: the probe readings of this cycle. Never allocates or blocks (a backend may wait
    /// a bounded time for a reading that is due).
    fn read(&mut self, out: &mut Reading) -> Result<(), HalError>;

    /// Real-time: the actuator commands of this cycle. Never allocates or blocks.
    fn write(&mut self, command: &Command) -> Result<(), HalError>;

    /// Real-time and idempotent: actuators to zero force, amplifiers disabled. Callable in any
    /// state; called on every fault and at every stop.
    fn safe_stop(&mut self) -> Result<(), HalError>;

    /// Non-real-time: disarm and close.
    fn deactivate(&mut self) -> Result<(), HalError>;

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

    /// Non-real-time (after the loop): the CAN session's counters for the run summary; `None`
    /// for a backend without a CAN session.
    fn can_session_stats(&self) -> Option<can::SessionStats> {
        None
    }
}

/// A boxed backend is a backend (the daemon picks one at run time).
impl<H: Hal + ?Sized> Hal for Box<H> {
    fn name(&self) -> &'static str {
        (**self).name()
    }
    fn configure(&mut self) -> Result<(), HalError> {
        (**self).configure()
    }
    fn activate(&mut self) -> Result<(), HalError> {
        (**self).activate()
    }
    #[inline]
    fn read(&mut self, out: &mut Reading) -> Result<(), HalError> {
        (**self).read(out)
    }
    #[inline]
    fn write(&mut self, command: &Command) -> Result<(), HalError> {
        (**self).write(command)
    }
    fn safe_stop(&mut self) -> Result<(), HalError> {
        (**self).safe_stop()
    }
    fn deactivate(&mut self) -> Result<(), HalError> {
        (**self).deactivate()
    }
    fn device_paced(&self) -> bool {
        (**self).device_paced()
    }
    #[inline]
    fn sample_to_command_ns(&self) -> Option<u64> {
        (**self).sample_to_command_ns()
    }
    fn can_session_stats(&self) -> Option<can::SessionStats> {
        (**self).can_session_stats()
    }
}
