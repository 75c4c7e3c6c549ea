//! The kernel's receive timestamps (`SO_TIMESTAMPNS`), brought onto CLOCK_MONOTONIC, and its
//! count of frames dropped at the full receive queue (`SO_RXQ_OVFL`).

use socketcan::CanRawFrame;

use super::{SocketIo, monotonic_now_ns};

impl SocketIo {
    /// Whether frames come with the kernel's receive timestamp.
    pub fn kernel_timestamps(&self) -> bool {
        self.timestamps
    }

    /// Each frame read then carries the kernel's receive time and its running count of the
    /// frames it dropped at this socket's full receive queue. The error names the option.
    pub(super) fn enable_receive_control(&mut self) -> Result<(), (&'static str, std::io::Error)> {
        self.turn_on(libc::SO_TIMESTAMPNS)
            .map_err(|e| ("receive timestamps (SO_TIMESTAMPNS)", e))?;
        self.timestamps = true;
        self.turn_on(libc::SO_RXQ_OVFL)
            .map_err(|e| ("the receive queue's drop count (SO_RXQ_OVFL)", e))
    }

    fn turn_on(&self, option: libc::c_int) -> std::io::Result<()> {
        let on: libc::c_int = 1;
        // SAFETY: a valid fd and a c_int option value of the size given.
        let rc = unsafe {
            libc::setsockopt(
                self.raw_fd(),
                libc::SOL_SOCKET,
                option,
                (&on as *const libc::c_int).cast(),
                std::mem::size_of::<libc::c_int>() as libc::socklen_t,
            )
        };
        if rc != 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(())
    }

    /// One `recvmsg(2)`, non-blocking: the frame (classic by its size, else FD) and its
    /// control messages. Stack buffers only.
    pub(super) fn recv_timestamped(&self) -> std::io::Result<(CanRawFrame, Control)> {
        // SAFETY: all-zero is a valid canfd_frame (plain integers and bytes).
        let mut frame: libc::canfd_frame = unsafe { std::mem::zeroed() };
        let mut iov = libc::iovec {
            iov_base: (&mut frame as *mut libc::canfd_frame).cast(),
            iov_len: std::mem::size_of::<libc::canfd_frame>(),
        };
        // Room for a timespec and a u32 control message (32 + 24 bytes), 8-byte aligned.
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
        let mut found = Control::default();
        // SAFETY: the CMSG macros walk the control buffer recvmsg filled, within its length.
        unsafe {
            let mut cmsg = libc::CMSG_FIRSTHDR(&msg);
            while !cmsg.is_null() {
                if (*cmsg).cmsg_level == libc::SOL_SOCKET {
                    let data = libc::CMSG_DATA(cmsg);
                    match (*cmsg).cmsg_type {
                        libc::SCM_TIMESTAMPNS => {
                            found.stamp =
                                Some(std::ptr::read_unaligned(data.cast::<libc::timespec>()));
                        }
                        libc::SO_RXQ_OVFL => {
                            found.dropped = Some(std::ptr::read_unaligned(data.cast::<u32>()));
                        }
                        _ => {}
                    }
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
        Ok((raw, found))
    }
}

/// What a frame's control messages said.
#[derive(Debug, Default, Clone, Copy)]
pub(super) struct Control {
    /// The kernel's receive time, CLOCK_REALTIME (`SCM_TIMESTAMPNS`).
    pub stamp: Option<libc::timespec>,
    /// The frames dropped at the full receive queue since the socket opened (`SO_RXQ_OVFL`;
    /// the kernel sends it once the count is not zero).
    pub dropped: Option<u32>,
}

/// A CLOCK_REALTIME instant (a kernel receive timestamp) on CLOCK_MONOTONIC: now on the
/// monotonic clock minus its age on the realtime clock.
pub(super) fn monotonic_from_realtime(stamp: libc::timespec) -> u64 {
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
