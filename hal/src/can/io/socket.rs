//! [`SocketIo`]'s raw socket: opening it (classic or FD, filters, error mask, own frames
//! off), and [`CanIo`] on it.

use std::os::fd::{AsRawFd, OwnedFd};

use socketcan::{CanFdSocket, CanFilter, CanRawFrame, CanSocket, Socket, SocketOptions};

use super::frames::{CAN_EFF_FLAG, CAN_RTR_FLAG, classic_frame, error_frame, fd_frame, from_raw};
use super::timestamps::monotonic_from_realtime;
use super::{
    AnySocket, CanIo, ErrorFrame, Received, SendError, SocketIo, SocketSetup, monotonic_now_ns,
};
use crate::can::RawFrame;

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
            rx_dropped: 0,
            dilation: u64::from(setup.time_dilation.max(1)),
        };
        io.options(|s| s.set_nonblocking_any(true))
            .map_err(|e| context("setting non-blocking mode", e))?;
        io.enable_receive_control()
            .map_err(|(what, e)| context(&format!("turning on {what}"), e))?;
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
            rx_dropped: 0,
            dilation: 1,
        };
        io.options(|s| s.set_nonblocking_any(true))
            .map_err(|e| format!("{interface}: setting non-blocking mode: {e}"))?;
        io.enable_receive_control()
            .map_err(|(what, e)| format!("{interface}: turning on {what}: {e}"))?;
        Ok(io)
    }

    /// The interface the socket is bound to.
    pub fn interface(&self) -> &str {
        &self.interface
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

    pub(super) fn raw_fd(&self) -> i32 {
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
pub(super) fn fd_mtu_problem(interface: &str, mtu_text: &str) -> Option<String> {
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
        let frame = error_frame(frame);
        let result = match &self.socket {
            AnySocket::Classic(s) => s.write_frame(&frame),
            AnySocket::Fd(s) => s.write_frame(&frame),
        };
        result.map_err(|e| send_error(&e))
    }

    fn try_recv(&mut self) -> Result<Option<Received>, i32> {
        loop {
            let raw = if self.timestamps {
                self.recv_timestamped().map(|(raw, control)| {
                    self.last_rx_ns = control
                        .stamp
                        .map(|t| monotonic_from_realtime(t) / self.dilation);
                    if let Some(dropped) = control.dropped {
                        self.rx_dropped = dropped;
                    }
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

    fn receive_queue_drops(&self) -> u64 {
        u64::from(self.rx_dropped)
    }
}

pub(super) fn send_error(e: &std::io::Error) -> SendError {
    match e.raw_os_error() {
        Some(libc::ENOBUFS) | Some(libc::EAGAIN) => SendError::QueueFull,
        Some(errno) => SendError::Io(errno),
        None => SendError::Io(libc::EIO),
    }
}
