//! Frame I/O: the [`CanIo`] trait the backend and the device emulator drive, and
//! [`SocketIo`], its implementation on a Linux SocketCAN raw socket (the `socketcan` crate).
//!
//! The trait is the seam between the protocol logic and the kernel: everything above it
//! (counters, heartbeats, EMCY, timeouts, lockstep) runs unchanged over an in-memory fake in
//! the unit tests, on a machine without AF_CAN.
//!
//! # Real-time behaviour of [`SocketIo`]
//!
//! The socket is non-blocking. [`CanIo::send`] is one `write(2)` of a `can_frame` /
//! `canfd_frame` built on the stack; a full queue (ENOBUFS from the qdisc, EAGAIN from the
//! socket buffer) is reported at once, never waited out. [`CanIo::try_recv`] is one `read(2)`
//! into a stack buffer (`socketcan`'s `read_raw_frame`, which allocates nothing: the frame
//! is a plain C struct and its errors are `io::Error`s built from an errno or an
//! `ErrorKind`, neither of which allocates). [`CanIo::wait_until`] is one `ppoll(2)` on the
//! socket with the time left until an absolute CLOCK_MONOTONIC deadline, at nanosecond
//! resolution: the thread sleeps in the kernel until a frame arrives or the deadline
//! passes, it never spins. Callers loop `try_recv` / `wait_until` and re-read the clock after
//! each wake, so a signal (EINTR) or a frame they do not want cannot stretch the wait past
//! the deadline.

mod frames;
mod socket;
mod timestamps;

use socketcan::{CanFdSocket, CanSocket};

use super::RawFrame;

/// An error frame: the kernel's report of a controller or bus condition
/// (`linux/can/error.h`): class bits from the id word, details in the data bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ErrorFrame {
    /// Error class bits (`CAN_ERR_BUSOFF`, `CAN_ERR_CRTL`, ...).
    pub class: u32,
    /// Details: data\[1\] holds the controller problems, data\[6..=7\] the error counters.
    pub data: [u8; 8],
}

/// One thing a CAN socket delivers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Received {
    /// A data frame (classic or FD).
    Frame(RawFrame),
    /// An error frame (only delivered for the classes of the socket's error mask).
    Error(ErrorFrame),
}

/// Why a frame was not sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SendError {
    /// The transmit queue is full (ENOBUFS from the interface queue, or EAGAIN from the
    /// socket's send buffer): the frame was dropped, nothing was waited for.
    QueueFull,
    /// Another operating-system error (errno).
    Io(i32),
}

/// Non-blocking frame I/O with a bounded wait and a monotonic clock.
///
/// Every method is real-time safe in the implementations here: no allocation, no lock, no
/// wait beyond the deadline given.
pub trait CanIo {
    /// Sends one frame now; a full queue is an error, never a wait.
    fn send(&mut self, frame: &RawFrame) -> Result<(), SendError>;

    /// Sends one error frame (the device emulator's simulated bus faults; a real controller's
    /// driver makes these itself). Implementations that cannot send one return `Io(EINVAL)`.
    fn send_error(&mut self, frame: &ErrorFrame) -> Result<(), SendError>;

    /// The next received frame, if one is queued; never waits. Errors are errnos.
    fn try_recv(&mut self) -> Result<Option<Received>, i32>;

    /// Waits until a frame may be ready or `deadline_ns` (CLOCK_MONOTONIC) has passed, which
    /// ever comes first. It may return early (a signal); callers re-check the clock.
    fn wait_until(&mut self, deadline_ns: u64) -> Result<(), i32>;

    /// CLOCK_MONOTONIC now, ns.
    fn now_ns(&self) -> u64;

    /// When the frame [`CanIo::try_recv`] returned last was received, on the clock of
    /// [`CanIo::now_ns`]: the kernel's receive timestamp where there is one (`SO_TIMESTAMPNS`),
    /// else `None` (the caller then takes the time it handled the frame).
    fn last_rx_timestamp_ns(&self) -> Option<u64> {
        None
    }

    /// Frames dropped on their way in because the receive queue was full (the kernel's
    /// `SO_RXQ_OVFL` count for a socket), since it opened: a reader that fell that far
    /// behind lost frames, and the probe's sample count has a gap.
    fn receive_queue_drops(&self) -> u64 {
        0
    }
}

/// CLOCK_MONOTONIC, ns (vDSO, no system call, no allocation).
pub fn monotonic_now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec to a valid pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    u64::try_from(ts.tv_sec).unwrap_or(0) * 1_000_000_000 + u64::try_from(ts.tv_nsec).unwrap_or(0)
}

/// The socket, classic or FD, as the config's `fd` says.
#[derive(Debug)]
enum AnySocket {
    Classic(CanSocket),
    Fd(CanFdSocket),
}

/// [`CanIo`] on a SocketCAN raw socket bound to one interface.
#[derive(Debug)]
pub struct SocketIo {
    socket: AnySocket,
    interface: String,
    /// `SO_TIMESTAMPNS` is on: each frame comes with the kernel's receive time.
    timestamps: bool,
    /// The receive time of the last frame read, CLOCK_MONOTONIC ns.
    last_rx_ns: Option<u64>,
    /// The kernel's count of frames dropped at this socket's full receive queue
    /// (`SO_RXQ_OVFL`), as the last frame read carried it.
    rx_dropped: u32,
    /// The clock runs this many times slower than CLOCK_MONOTONIC (`can.time_dilation`).
    dilation: u64,
}

/// What [`SocketIo::open`] sets up.
#[derive(Debug, Clone)]
pub struct SocketSetup<'a> {
    /// Interface name ("can0", "vcan0").
    pub interface: &'a str,
    /// Open a CAN FD socket (it sends and receives both FD and classic frames).
    pub fd: bool,
    /// Standard (11-bit) identifiers to receive; every other data frame is dropped by the
    /// kernel. `None` receives everything (the device emulator).
    pub receive_ids: Option<&'a [u32]>,
    /// Error classes to receive as error frames (`CAN_ERR_*` bits; 0 = none).
    pub error_mask: u32,
    /// [`CanIo::now_ns`], the receive timestamps and the waits run this many times slower
    /// than CLOCK_MONOTONIC (`can.time_dilation`; 1 = real time).
    pub time_dilation: u32,
}

/// Checks that the frame conversions keep what the codec put in (the kernel side needs a
/// CAN stack; the VM test covers it).
#[cfg(test)]
mod tests;
