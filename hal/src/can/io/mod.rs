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

use std::os::fd::{AsRawFd, OwnedFd};

use socketcan::frame::{can_frame_default, canfd_frame_default};
use socketcan::{
    CanFdFrame, CanFdSocket, CanFilter, CanFrame, CanRawFrame, CanSocket, Socket, SocketOptions,
};

use super::RawFrame;

/// Bit 31 of a SocketCAN id word: 29-bit identifier.
const CAN_EFF_FLAG: u32 = libc::CAN_EFF_FLAG;
/// Bit 30: remote transmission request.
const CAN_RTR_FLAG: u32 = libc::CAN_RTR_FLAG;
/// Bit 29: error frame (the rest of the id word is the error class).
const CAN_ERR_FLAG: u32 = libc::CAN_ERR_FLAG;
/// The error class bits of an error frame's id word.
const CAN_ERR_MASK: u32 = libc::CAN_ERR_MASK;
/// canfd_frame.flags: bit-rate switch for the data phase.
const CANFD_BRS: u8 = libc::CANFD_BRS as u8;
/// canfd_frame.flags: this is an FD frame (set by the kernel on receive).
const CANFD_FDF: u8 = libc::CANFD_FDF as u8;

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

impl SocketIo {
    /// Opens, binds and configures the socket: non-blocking, receive filters, error mask.
    /// Errors name the interface and the step that failed.
    pub fn open(setup: &SocketSetup<'_>) -> Result<Self, String> {
        let interface = setup.interface;
        let context = |step: &str, e: std::io::Error| {
            format!("CAN interface {interface:?}: {step}: {e}{}", hint(&e))
        };
        if setup.fd {
            check_fd_mtu(interface)?;
        }
        let socket = if setup.fd {
            AnySocket::Fd(
                CanFdSocket::open(interface)
                    .map_err(|e| context("opening a CAN FD raw socket", e))?,
            )
        } else {
            AnySocket::Classic(
                CanSocket::open(interface).map_err(|e| context("opening a CAN raw socket", e))?,
            )
        };
        let mut io = SocketIo {
            socket,
            interface: interface.to_owned(),
            timestamps: false,
            last_rx_ns: None,
            dilation: u64::from(setup.time_dilation.max(1)),
        };
        io.options(|s| s.set_nonblocking_any(true))
            .map_err(|e| context("setting non-blocking mode", e))?;
        io.enable_timestamps()
            .map_err(|e| context("turning on receive timestamps (SO_TIMESTAMPNS)", e))?;
        // Own frames stay out (the kernel's default, made explicit): whatever SYNC or RPDO this
        // socket receives, another socket or node sent. Loopback stays on, so other sockets on
        // this machine (a second daemon, the emulator) see this one's frames.
        io.options(|s| s.set_recv_own_msgs_any(false))
            .map_err(|e| context("turning off the reception of own frames", e))?;
        if let Some(ids) = setup.receive_ids {
            let filters: Vec<CanFilter> = ids.iter().map(|&id| exact_standard_id(id)).collect();
            io.options(|s| s.set_filters_any(&filters))
                .map_err(|e| context("setting the receive filters", e))?;
        }
        io.options(|s| s.set_error_filter(setup.error_mask))
            .map_err(|e| context("setting the error-frame mask", e))?;
        Ok(io)
    }

    /// Wraps a socket opened elsewhere (a test's socketpair, or a socket handed over by a
    /// supervisor) and makes it non-blocking. Filters and the error mask are CAN socket
    /// options: set them before, if the socket is a CAN socket at all.
    pub fn from_fd(socket: OwnedFd, fd: bool, interface: &str) -> Result<Self, String> {
        let socket = if fd {
            AnySocket::Fd(CanFdSocket::from(socket))
        } else {
            AnySocket::Classic(CanSocket::from(socket))
        };
        let mut io = SocketIo {
            socket,
            interface: interface.to_owned(),
            timestamps: false,
            last_rx_ns: None,
            dilation: 1,
        };
        io.options(|s| s.set_nonblocking_any(true))
            .map_err(|e| format!("{interface}: setting non-blocking mode: {e}"))?;
        io.enable_timestamps()
            .map_err(|e| format!("{interface}: turning on receive timestamps: {e}"))?;
        Ok(io)
    }

    /// The interface the socket is bound to.
    pub fn interface(&self) -> &str {
        &self.interface
    }

    /// Whether frames come with the kernel's receive timestamp.
    pub fn kernel_timestamps(&self) -> bool {
        self.timestamps
    }

    fn enable_timestamps(&mut self) -> std::io::Result<()> {
        let on: libc::c_int = 1;
        // SAFETY: a valid fd and a c_int option value of the size given.
        let rc = unsafe {
            libc::setsockopt(
                self.raw_fd(),
                libc::SOL_SOCKET,
                libc::SO_TIMESTAMPNS,
                (&on as *const libc::c_int).cast(),
                std::mem::size_of::<libc::c_int>() as libc::socklen_t,
            )
        };
        if rc != 0 {
            return Err(std::io::Error::last_os_error());
        }
        self.timestamps = true;
        Ok(())
    }

    /// One `recvmsg(2)`, non-blocking: the frame (classic by its size, else FD) and the
    /// kernel's receive time (CLOCK_REALTIME, from the `SCM_TIMESTAMPNS` control message).
    /// Stack buffers only.
    fn recv_timestamped(&self) -> std::io::Result<(CanRawFrame, Option<libc::timespec>)> {
        // SAFETY: all-zero is a valid canfd_frame (plain integers and bytes).
        let mut frame: libc::canfd_frame = unsafe { std::mem::zeroed() };
        let mut iov = libc::iovec {
            iov_base: (&mut frame as *mut libc::canfd_frame).cast(),
            iov_len: std::mem::size_of::<libc::canfd_frame>(),
        };
        // Room for one timespec control message, 8-byte aligned.
        let mut control = [0_u64; 8];
        // SAFETY: all-zero is a valid msghdr (null pointers, zero lengths), filled in below.
        let mut msg: libc::msghdr = unsafe { std::mem::zeroed() };
        msg.msg_iov = &mut iov;
        msg.msg_iovlen = 1;
        msg.msg_control = control.as_mut_ptr().cast();
        msg.msg_controllen = std::mem::size_of_val(&control) as _;
        // SAFETY: msg points at live stack buffers of the sizes it states.
        let n = unsafe { libc::recvmsg(self.raw_fd(), &mut msg, libc::MSG_DONTWAIT) };
        if n < 0 {
            return Err(std::io::Error::last_os_error());
        }
        let mut stamp = None;
        // SAFETY: the CMSG macros walk the control buffer recvmsg filled, within its length.
        unsafe {
            let mut cmsg = libc::CMSG_FIRSTHDR(&msg);
            while !cmsg.is_null() {
                if (*cmsg).cmsg_level == libc::SOL_SOCKET
                    && (*cmsg).cmsg_type == libc::SCM_TIMESTAMPNS
                {
                    stamp = Some(std::ptr::read_unaligned(
                        libc::CMSG_DATA(cmsg).cast::<libc::timespec>(),
                    ));
                }
                cmsg = libc::CMSG_NXTHDR(&msg, cmsg);
            }
        }
        let raw = if n as usize == std::mem::size_of::<libc::can_frame>() {
            // SAFETY: all-zero is a valid can_frame; the kernel wrote a can_frame's bytes.
            let mut classic: libc::can_frame = unsafe { std::mem::zeroed() };
            // SAFETY: both are plain-old-data; the first 16 bytes of `frame` hold the frame.
            unsafe {
                std::ptr::copy_nonoverlapping(
                    (&frame as *const libc::canfd_frame).cast::<u8>(),
                    (&mut classic as *mut libc::can_frame).cast::<u8>(),
                    std::mem::size_of::<libc::can_frame>(),
                );
            }
            CanRawFrame::Classic(classic)
        } else if n as usize == std::mem::size_of::<libc::canfd_frame>() {
            CanRawFrame::Fd(frame)
        } else {
            return Err(std::io::Error::from_raw_os_error(libc::EMSGSIZE));
        };
        Ok((raw, stamp))
    }

    fn options<T>(
        &self,
        f: impl FnOnce(&dyn SocketControl) -> std::io::Result<T>,
    ) -> std::io::Result<T> {
        match &self.socket {
            AnySocket::Classic(s) => f(s),
            AnySocket::Fd(s) => f(s),
        }
    }

    fn raw_fd(&self) -> i32 {
        match &self.socket {
            AnySocket::Classic(s) => s.as_raw_fd(),
            AnySocket::Fd(s) => s.as_raw_fd(),
        }
    }
}

/// The socket options both socket types share, object-safe.
trait SocketControl {
    fn set_nonblocking_any(&self, on: bool) -> std::io::Result<()>;
    fn set_filters_any(&self, filters: &[CanFilter]) -> std::io::Result<()>;
    fn set_error_filter(&self, mask: u32) -> std::io::Result<()>;
    fn set_recv_own_msgs_any(&self, on: bool) -> std::io::Result<()>;
}

impl<S: Socket + SocketOptions> SocketControl for S {
    fn set_nonblocking_any(&self, on: bool) -> std::io::Result<()> {
        self.set_nonblocking(on)
    }
    fn set_filters_any(&self, filters: &[CanFilter]) -> std::io::Result<()> {
        self.set_filters(filters)
    }
    fn set_error_filter(&self, mask: u32) -> std::io::Result<()> {
        SocketOptions::set_error_filter(self, mask)
    }
    fn set_recv_own_msgs_any(&self, on: bool) -> std::io::Result<()> {
        self.set_recv_own_msgs(on)
    }
}

/// A filter passing exactly one standard-format data frame identifier: the mask covers the
/// 11 id bits and the EFF and RTR flags, so neither a 29-bit id with the same low bits nor a
/// remote frame gets through.
fn exact_standard_id(id: u32) -> CanFilter {
    CanFilter::new(id, libc::CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG)
}

/// An FD socket on an interface in classic mode opens fine, and then every FD frame fails
/// with EINVAL: refuse it at setup, when the MTU says so (72 bytes = `canfd_frame`).
fn check_fd_mtu(interface: &str) -> Result<(), String> {
    // No sysfs entry: the open reports a missing interface itself.
    match std::fs::read_to_string(format!("/sys/class/net/{interface}/mtu")) {
        Ok(text) => fd_mtu_problem(interface, &text).map_or(Ok(()), Err),
        Err(_) => Ok(()),
    }
}

/// The problem with an interface of MTU `mtu_text` for CAN FD, if any.
fn fd_mtu_problem(interface: &str, mtu_text: &str) -> Option<String> {
    let mtu = mtu_text.trim().parse::<usize>().ok()?;
    (mtu < libc::CANFD_MTU).then(|| {
        format!(
            "CAN interface {interface:?} is in classic CAN mode (MTU {mtu}), but can.fd = true: \
             set it up for CAN FD, e.g. `ip link set {interface} type can bitrate 1000000 dbitrate 5000000 fd on`"
        )
    })
}

/// A hint for the errors people meet first.
fn hint(e: &std::io::Error) -> &'static str {
    match e.raw_os_error() {
        Some(libc::EAFNOSUPPORT) => {
            " (this kernel has no AF_CAN: load the can and can-raw modules, or run on a kernel with CAN support)"
        }
        Some(libc::ENODEV) => {
            " (no such interface: `ip link show` lists them; a virtual bus is `ip link add dev vcan0 type vcan`)"
        }
        _ => "",
    }
}

impl CanIo for SocketIo {
    fn send(&mut self, frame: &RawFrame) -> Result<(), SendError> {
        let result = match &self.socket {
            AnySocket::Classic(s) => s.write_frame(&classic_frame(frame)),
            AnySocket::Fd(s) => {
                if frame.fd {
                    s.write_frame(&fd_frame(frame))
                } else {
                    s.write_frame(&classic_frame(frame))
                }
            }
        };
        result.map_err(|e| send_error(&e))
    }

    fn send_error(&mut self, frame: &ErrorFrame) -> Result<(), SendError> {
        let mut raw = can_frame_default();
        raw.can_id = CAN_ERR_FLAG | (frame.class & CAN_ERR_MASK);
        raw.can_dlc = 8;
        raw.data = frame.data;
        let frame = CanFrame::from(raw);
        let result = match &self.socket {
            AnySocket::Classic(s) => s.write_frame(&frame),
            AnySocket::Fd(s) => s.write_frame(&frame),
        };
        result.map_err(|e| send_error(&e))
    }

    fn try_recv(&mut self) -> Result<Option<Received>, i32> {
        loop {
            let raw = if self.timestamps {
                self.recv_timestamped().map(|(raw, stamp)| {
                    self.last_rx_ns = stamp.map(|t| monotonic_from_realtime(t) / self.dilation);
                    raw
                })
            } else {
                self.last_rx_ns = None;
                match &self.socket {
                    AnySocket::Classic(s) => s.read_raw_frame().map(CanRawFrame::Classic),
                    AnySocket::Fd(s) => s.read_raw_frame(),
                }
            };
            let raw = match raw {
                Ok(raw) => raw,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e.raw_os_error().unwrap_or(libc::EIO)),
            };
            // Remote frames are not part of the protocol (the filters keep them out anyway).
            if let Some(received) = from_raw(&raw) {
                return Ok(Some(received));
            }
        }
    }

    fn wait_until(&mut self, deadline_ns: u64) -> Result<(), i32> {
        let now = self.now_ns();
        if now >= deadline_ns {
            return Ok(());
        }
        let left = (deadline_ns - now).saturating_mul(self.dilation);
        let timeout = libc::timespec {
            tv_sec: libc::time_t::try_from(left / 1_000_000_000).unwrap_or(libc::time_t::MAX),
            tv_nsec: (left % 1_000_000_000) as libc::c_long,
        };
        let mut pollfd = libc::pollfd {
            fd: self.raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
        let rc = unsafe { libc::ppoll(&mut pollfd, 1, &timeout, std::ptr::null()) };
        if rc < 0 {
            let errno = std::io::Error::last_os_error()
                .raw_os_error()
                .unwrap_or(libc::EIO);
            if errno != libc::EINTR {
                return Err(errno);
            }
        }
        Ok(())
    }

    fn now_ns(&self) -> u64 {
        monotonic_now_ns() / self.dilation
    }

    fn last_rx_timestamp_ns(&self) -> Option<u64> {
        self.last_rx_ns
    }
}

/// A CLOCK_REALTIME instant (a kernel receive timestamp) on CLOCK_MONOTONIC: now on the
/// monotonic clock minus its age on the realtime clock.
fn monotonic_from_realtime(stamp: libc::timespec) -> u64 {
    let mut real = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec to a valid pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_REALTIME, &mut real) };
    let ns = |t: &libc::timespec| -> i128 {
        i128::from(t.tv_sec) * 1_000_000_000 + i128::from(t.tv_nsec)
    };
    let age = (ns(&real) - ns(&stamp)).max(0);
    let mono = i128::from(monotonic_now_ns());
    u64::try_from(mono - age).unwrap_or(0)
}

fn send_error(e: &std::io::Error) -> SendError {
    match e.raw_os_error() {
        Some(libc::ENOBUFS) | Some(libc::EAGAIN) => SendError::QueueFull,
        Some(errno) => SendError::Io(errno),
        None => SendError::Io(libc::EIO),
    }
}

/// A classic `can_frame` carrying `frame` (at most 8 bytes; the codec never builds more).
fn classic_frame(frame: &RawFrame) -> CanFrame {
    let mut raw = can_frame_default();
    raw.can_id = id_word(frame);
    let len = usize::from(frame.len.min(8));
    raw.can_dlc = len as u8;
    raw.data[..len].copy_from_slice(&frame.data[..len]);
    CanFrame::from(raw)
}

/// A `canfd_frame` with bit-rate switch carrying `frame`.
fn fd_frame(frame: &RawFrame) -> CanFdFrame {
    let mut raw = canfd_frame_default();
    raw.can_id = id_word(frame);
    let len = usize::from(frame.len.min(64));
    raw.len = len as u8;
    raw.flags = CANFD_BRS | CANFD_FDF;
    raw.data[..len].copy_from_slice(&frame.data[..len]);
    CanFdFrame::from(raw)
}

fn id_word(frame: &RawFrame) -> u32 {
    if frame.extended {
        (frame.id & libc::CAN_EFF_MASK) | CAN_EFF_FLAG
    } else {
        frame.id & libc::CAN_SFF_MASK
    }
}

/// What a raw socket frame is: data, error, or (None) a remote frame.
fn from_raw(raw: &CanRawFrame) -> Option<Received> {
    let (id_word, fd, len, data): (u32, bool, u8, &[u8]) = match raw {
        CanRawFrame::Classic(f) => (f.can_id, false, f.can_dlc.min(8), &f.data[..]),
        CanRawFrame::Fd(f) => (f.can_id, true, f.len.min(64), &f.data[..]),
    };
    if id_word & CAN_ERR_FLAG != 0 {
        let mut details = [0_u8; 8];
        details.copy_from_slice(&data[..8]);
        return Some(Received::Error(ErrorFrame {
            class: id_word & CAN_ERR_MASK,
            data: details,
        }));
    }
    if id_word & CAN_RTR_FLAG != 0 {
        return None;
    }
    let extended = id_word & CAN_EFF_FLAG != 0;
    let mut frame = RawFrame::zeroed(
        if extended {
            id_word & libc::CAN_EFF_MASK
        } else {
            id_word & libc::CAN_SFF_MASK
        },
        fd,
        len,
    );
    frame.extended = extended;
    frame.data[..usize::from(len)].copy_from_slice(&data[..usize::from(len)]);
    Some(Received::Frame(frame))
}

/// Checks that the frame conversions keep what the codec put in (the kernel side needs a
/// CAN stack; the VM test covers it).
#[cfg(test)]
mod tests {
    use super::*;
    use socketcan::frame::AsPtr;

    fn round_trip(frame: &RawFrame) -> Option<Received> {
        if frame.fd {
            let f = fd_frame(frame);
            // SAFETY: AsPtr::as_ptr points at the canfd_frame inside.
            let raw = unsafe { *f.as_ptr() };
            from_raw(&CanRawFrame::Fd(raw))
        } else {
            let f = classic_frame(frame);
            // SAFETY: as above, a can_frame.
            let raw = unsafe { *f.as_ptr() };
            from_raw(&CanRawFrame::Classic(raw))
        }
    }

    #[test]
    fn classic_and_fd_frames_survive_the_socket_structs() {
        let classic =
            RawFrame::from_payload(0x190, false, &[1, 2, 3, 4, 5, 6, 7, 8]).expect("8 bytes");
        assert_eq!(round_trip(&classic), Some(Received::Frame(classic)));
        let fd = RawFrame::from_payload(0x220, true, &[9; 12]).expect("12 bytes");
        assert_eq!(round_trip(&fd), Some(Received::Frame(fd)));
    }

    #[test]
    fn error_and_remote_frames_are_told_apart() {
        let mut raw = can_frame_default();
        raw.can_id = CAN_ERR_FLAG | libc::CAN_ERR_BUSOFF;
        raw.can_dlc = 8;
        raw.data[1] = 0x20;
        let Some(Received::Error(e)) = from_raw(&CanRawFrame::Classic(raw)) else {
            panic!("an error frame");
        };
        assert_eq!(e.class, libc::CAN_ERR_BUSOFF);
        assert_eq!(e.data[1], 0x20);
        raw.can_id = 0x190 | CAN_RTR_FLAG;
        assert_eq!(from_raw(&CanRawFrame::Classic(raw)), None);
    }

    #[test]
    fn a_classic_interface_is_refused_for_can_fd() {
        let problem = fd_mtu_problem("can0", "16\n").expect("MTU 16 is classic");
        assert!(
            problem.contains("\"can0\" is in classic CAN mode (MTU 16)"),
            "{problem}"
        );
        assert_eq!(fd_mtu_problem("can0", "72\n"), None);
        assert_eq!(
            fd_mtu_problem("can0", "garbage"),
            None,
            "unreadable: let the open decide"
        );
    }

    #[test]
    fn full_queues_are_queue_full_not_io_errors() {
        for errno in [libc::ENOBUFS, libc::EAGAIN] {
            assert_eq!(
                send_error(&std::io::Error::from_raw_os_error(errno)),
                SendError::QueueFull
            );
        }
        assert_eq!(
            send_error(&std::io::Error::from_raw_os_error(libc::ENETDOWN)),
            SendError::Io(libc::ENETDOWN)
        );
    }
}
