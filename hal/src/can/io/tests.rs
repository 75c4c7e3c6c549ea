use socketcan::CanRawFrame;
use socketcan::frame::{AsPtr, can_frame_default};

use super::frames::{CAN_ERR_FLAG, CAN_RTR_FLAG, classic_frame, fd_frame, from_raw};
use super::socket::{fd_mtu_problem, send_error};
use super::*;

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
    let classic = RawFrame::from_payload(0x190, false, &[1, 2, 3, 4, 5, 6, 7, 8]).expect("8 bytes");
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
