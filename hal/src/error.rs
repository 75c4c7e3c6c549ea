//! The HAL's errors, split by where they happen (as embedded-hal does):
//!
//! - [`RtError`]: what `read`, `write` and `safe_stop` return on the control thread. `Copy`,
//!   no heap, at most 24 bytes, so the real-time path returns one without allocating. The
//!   backend-neutral variants are here; a backend's own faults are a [`BackendFault`] in
//!   [`RtError::Backend`]: an [`ErrorKind`], two figures and the backend's words for them.
//! - [`SetupError`]: what `configure`, `activate` and `deactivate` return outside the loop.
//!   It carries text naming the device, file or key, and the [`RtError`] behind it if there
//!   was one.
//!
//! Both have a [`kind`](RtError::kind): an [`ErrorKind`] that says what to look at, whatever
//! the backend. Its [`index`](ErrorKind::index) is part of the telemetry fault codes.

use crate::Lifecycle;
use std::fmt;

/// What kind of problem an error is, across backends: what a maintenance person looks at.
///
/// The index ([`ErrorKind::index`]) is stable and below 50 (it is part of the supervisor's
/// fault codes, 400 + index on read, 450 + index on write); a new kind takes the next free
/// number, an index is never reused:
///
/// | index | kind | look at |
/// | --- | --- | --- |
/// | 0 | `Other` | the error text |
/// | 1 | `Lifecycle` | the software: a call in the wrong lifecycle state |
/// | 2 | `Timeout` | the probe and its wiring: no reading in time |
/// | 3 | `StaleData` | the probe: counter repeated (stuck) or skipped (frames lost) |
/// | 4 | `InvalidCommand` | the controller: a force that is not a number |
/// | 5 | `DeviceFault` | the device named: it reported an error of its own (EMCY) |
/// | 6 | `LinkLost` | the node named: silent, rebooted or stopped |
/// | 7 | `Bus` | the bus: cabling, termination, bit rate (error passive, bus off) |
/// | 8 | `Overrun` | the bus load or the host: a full queue or buffer lost frames |
/// | 9 | `Protocol` | the node's configuration: a frame that does not decode |
/// | 10 | `BusIntruder` | the bus: another master or a second producer |
/// | 11 | `Clock` | the probe's sampling clock: lost, drifting or jumping |
/// | 12 | `Io` | the host: an operating-system error (errno) |
/// | 13 | `Config` | the configuration or the setup: a key, a file, an interface |
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
#[repr(u8)]
pub enum ErrorKind {
    /// None of the others.
    Other = 0,
    /// A call the backend's lifecycle state does not allow (a software fault).
    Lifecycle = 1,
    /// A reading that was due did not arrive within the bounded wait.
    Timeout = 2,
    /// The device's data did not advance (stuck) or skipped (lost frames).
    StaleData = 3,
    /// The command cannot be sent (a force that is not a number).
    InvalidCommand = 4,
    /// A device reported a fault of its own.
    DeviceFault = 5,
    /// A device stopped communicating or left its operational state.
    LinkLost = 6,
    /// The bus itself is in error (error passive, bus off, transmit timeout).
    Bus = 7,
    /// A queue or buffer was full: frames were not sent or were lost.
    Overrun = 8,
    /// A frame that does not decode.
    Protocol = 9,
    /// Someone else sends on the bus what only this daemon or its probe should.
    BusIntruder = 10,
    /// The device's sampling clock was lost or is off the loop's.
    Clock = 11,
    /// An operating-system I/O error.
    Io = 12,
    /// The configuration or the setup of a device, file or interface.
    Config = 13,
}

impl ErrorKind {
    /// Every kind, in index order.
    pub const ALL: [ErrorKind; 14] = [
        ErrorKind::Other,
        ErrorKind::Lifecycle,
        ErrorKind::Timeout,
        ErrorKind::StaleData,
        ErrorKind::InvalidCommand,
        ErrorKind::DeviceFault,
        ErrorKind::LinkLost,
        ErrorKind::Bus,
        ErrorKind::Overrun,
        ErrorKind::Protocol,
        ErrorKind::BusIntruder,
        ErrorKind::Clock,
        ErrorKind::Io,
        ErrorKind::Config,
    ];

    /// The stable index (see the table above), below 50.
    pub const fn index(self) -> u8 {
        self as u8
    }

    /// The kind of an index; `None` for one this build does not know.
    pub fn from_index(index: u8) -> Option<ErrorKind> {
        Self::ALL.get(usize::from(index)).copied()
    }

    /// A short description, for logs and operator displays.
    pub const fn description(self) -> &'static str {
        match self {
            ErrorKind::Other => "other error",
            ErrorKind::Lifecycle => "call not allowed in the backend's lifecycle state",
            ErrorKind::Timeout => "device reading not in time",
            ErrorKind::StaleData => "stale or out-of-sequence device data",
            ErrorKind::InvalidCommand => "command not sendable (not a number)",
            ErrorKind::DeviceFault => "device reported a fault",
            ErrorKind::LinkLost => "device silent or not operational",
            ErrorKind::Bus => "bus error",
            ErrorKind::Overrun => "queue or buffer full, frames lost",
            ErrorKind::Protocol => "undecodable frame",
            ErrorKind::BusIntruder => "another sender on the bus",
            ErrorKind::Clock => "device clock lost or off",
            ErrorKind::Io => "operating-system I/O error",
            ErrorKind::Config => "configuration or setup error",
        }
    }
}

impl fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.description())
    }
}

/// The [`Hal`](crate::Hal) calls, as a lifecycle error names them (one byte, not a string, to
/// keep [`RtError`] small).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HalCall {
    /// `configure`.
    Configure,
    /// `activate`.
    Activate,
    /// `read`.
    Read,
    /// `write`.
    Write,
    /// `safe_stop`.
    SafeStop,
    /// `deactivate`.
    Deactivate,
}

impl HalCall {
    /// The method's name.
    pub const fn name(self) -> &'static str {
        match self {
            HalCall::Configure => "configure",
            HalCall::Activate => "activate",
            HalCall::Read => "read",
            HalCall::Write => "write",
            HalCall::SafeStop => "safe_stop",
            HalCall::Deactivate => "deactivate",
        }
    }
}

impl fmt::Display for HalCall {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An error of the real-time calls (`read`, `write`, `safe_stop`): `Copy` data, no heap.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum RtError {
    /// A call that the lifecycle state does not allow.
    #[error("{call} is not allowed in the {state:?} state")]
    Lifecycle {
        /// The call made.
        call: HalCall,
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
    /// The command cannot be put on the wire (a force is NaN); a zero-force, disabled command
    /// was sent instead.
    #[error("force command of axis {axis} is not a number: sent zero force, amplifier disabled")]
    InvalidCommand {
        /// Axis index (0 radial, 1 tangential).
        axis: u8,
    },
    /// An operating-system error (errno).
    #[error("device I/O error: errno {errno}")]
    Io {
        /// The errno value.
        errno: i32,
    },
    /// A fault of a backend's own (its bus, its nodes, its protocol).
    #[error("{0}")]
    Backend(BackendFault),
}

impl RtError {
    /// What kind of problem this is.
    pub fn kind(&self) -> ErrorKind {
        match self {
            RtError::Lifecycle { .. } => ErrorKind::Lifecycle,
            RtError::ProbeTimeout { .. } => ErrorKind::Timeout,
            RtError::Counter { .. } => ErrorKind::StaleData,
            RtError::InvalidCommand { .. } => ErrorKind::InvalidCommand,
            RtError::Io { .. } => ErrorKind::Io,
            RtError::Backend(fault) => fault.kind(),
        }
    }
}

/// A class of a backend's faults: the backend, its code for the class, the class's kind and
/// how the backend words a fault of it. A backend keeps one `static` per class.
#[derive(Debug)]
pub struct FaultClass {
    /// The backend's name for its faults ("can").
    pub backend: &'static str,
    /// The backend's own code for the class.
    pub code: u8,
    /// What kind of problem a fault of the class is.
    pub kind: ErrorKind,
    /// The backend's text for a fault of the class with these figures.
    pub describe: fn(&FaultClass, [u32; 2], &mut fmt::Formatter<'_>) -> fmt::Result,
}

/// A backend's own real-time fault: its class and two figures (which node, how long), `Copy`,
/// no heap. The backend converts its own fault type to and from it.
#[derive(Clone, Copy)]
pub struct BackendFault {
    class: &'static FaultClass,
    detail: [u32; 2],
}

impl BackendFault {
    /// A fault of `class` with the figures `detail`.
    pub const fn new(class: &'static FaultClass, detail: [u32; 2]) -> Self {
        BackendFault { class, detail }
    }

    /// What kind of problem this is.
    pub fn kind(&self) -> ErrorKind {
        self.class.kind
    }

    /// Its class.
    pub fn class(&self) -> &'static FaultClass {
        self.class
    }

    /// Its figures, in the backend's terms.
    pub fn detail(&self) -> [u32; 2] {
        self.detail
    }
}

impl PartialEq for BackendFault {
    fn eq(&self, other: &Self) -> bool {
        self.class.backend == other.class.backend
            && self.class.code == other.class.code
            && self.detail == other.detail
    }
}

impl fmt::Display for BackendFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        (self.class.describe)(self.class, self.detail, f)
    }
}

impl fmt::Debug for BackendFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "BackendFault({} {}, {:?}: {self})",
            self.class.backend, self.class.code, self.detail
        )
    }
}

/// An error of the non-real-time calls (`configure`, `activate`, `deactivate`, building a
/// backend): text that names the device, file or key, and the real-time error behind it if
/// there was one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", Joined(.context, .source.as_ref()))]
pub struct SetupError {
    kind: ErrorKind,
    context: String,
    #[source]
    source: Option<RtError>,
}

impl SetupError {
    /// An error of `kind` described by `context` (which device, file or key, and what is wrong).
    pub fn new(kind: ErrorKind, context: impl Into<String>) -> Self {
        SetupError {
            kind,
            context: context.into(),
            source: None,
        }
    }

    /// A configuration or setup error ([`ErrorKind::Config`]) described by `context`.
    pub fn config(context: impl Into<String>) -> Self {
        Self::new(ErrorKind::Config, context)
    }

    /// The same error with `context` put before the text it has ("context: text").
    pub fn context(mut self, context: impl Into<String>) -> Self {
        let mut text = context.into();
        if !self.context.is_empty() {
            text.push_str(": ");
            text.push_str(&self.context);
        }
        self.context = text;
        self
    }

    /// What kind of problem this is (the real-time error's kind where there is one).
    pub fn kind(&self) -> ErrorKind {
        self.kind
    }

    /// The text naming where it happened (without the real-time error's).
    pub fn context_text(&self) -> &str {
        &self.context
    }

    /// The real-time error behind it, if there was one.
    pub fn rt_error(&self) -> Option<RtError> {
        self.source
    }
}

impl From<RtError> for SetupError {
    /// No text yet: add it with [`SetupError::context`].
    fn from(e: RtError) -> Self {
        SetupError {
            kind: e.kind(),
            context: String::new(),
            source: Some(e),
        }
    }
}

/// "context: real-time error", or either alone. Callers print no error chain, so the real-time
/// error's figures go into the text itself.
struct Joined<'a>(&'a str, Option<&'a RtError>);

impl fmt::Display for Joined<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.0.is_empty(), self.1) {
            (_, None) => f.write_str(self.0),
            (true, Some(e)) => write!(f, "{e}"),
            (false, Some(e)) => write!(f, "{}: {e}", self.0),
        }
    }
}

#[cfg(test)]
mod tests;
