//! `SocketIo`, the socket side of the backend, over a Unix datagram socketpair: the kernel
//! here has no AF_CAN, but a raw CAN socket is a datagram socket carrying `can_frame` /
//! `canfd_frame` structs, so the same read, write and ppoll paths run over a socketpair.
//! Checks the frame conversions, the non-blocking behaviour (a full queue is reported, never
//! waited out), the bounded wait, and that none of it allocates.

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations_in;
use lathe_hal::can::{CanIo, RawFrame, Received, SendError, SocketIo};
use socketcan::frame::canfd_frame_default;
use socketcan::{CanFdFrame, CanFdSocket, Socket};
use std::os::fd::OwnedFd;
use std::os::unix::net::UnixDatagram;

/// An FD `SocketIo` and the raw peer socket it talks to.
fn pair(fd: bool) -> (SocketIo, CanFdSocket) {
    let (a, b) = UnixDatagram::pair().unwrap_or_else(|e| panic!("socketpair: {e}"));
    let io = SocketIo::from_fd(OwnedFd::from(a), fd, "pair0").unwrap_or_else(|e| panic!("{e}"));
    let peer = CanFdSocket::from(OwnedFd::from(b));
    (io, peer)
}

#[test]
fn frames_cross_in_both_directions_unchanged() {
    let (mut io, peer) = pair(true);
    let rpdo = RawFrame::from_payload(0x220, true, &[1, 2, 3, 4, 5, 6, 7, 8, 0x13, 0, 0, 0])
        .expect("12 bytes");
    io.send(&rpdo).expect("send");
    let Ok(socketcan::CanRawFrame::Fd(raw)) = peer.read_raw_frame() else {
        panic!("an FD frame")
    };
    assert_eq!(raw.can_id, 0x220);
    assert_eq!(raw.len, 12);
    assert_eq!(
        raw.flags & libc::CANFD_BRS as u8,
        libc::CANFD_BRS as u8,
        "bit-rate switch on"
    );
    assert_eq!(&raw.data[..12], rpdo.payload());

    let mut tpdo = canfd_frame_default();
    tpdo.can_id = 0x190;
    tpdo.len = 12;
    tpdo.flags = libc::CANFD_FDF as u8;
    tpdo.data[..3].copy_from_slice(&[7, 8, 9]);
    peer.write_frame(&CanFdFrame::from(tpdo))
        .expect("peer write");
    let Ok(Some(Received::Frame(got))) = io.try_recv() else {
        panic!("a data frame")
    };
    assert_eq!((got.id, got.fd, got.len), (0x190, true, 12));
    assert_eq!(&got.data[..3], &[7, 8, 9]);
    assert_eq!(io.try_recv(), Ok(None), "nothing more queued, and no wait");
}

#[test]
fn error_frames_arrive_as_error_frames() {
    let (mut io, peer) = pair(false);
    let frame =
        socketcan::CanErrorFrame::new_error(libc::CAN_ERR_BUSOFF, &[]).expect("error frame");
    peer.write_frame(&frame).expect("peer write");
    let Ok(Some(Received::Error(e))) = io.try_recv() else {
        panic!("an error frame")
    };
    assert_eq!(e.class, libc::CAN_ERR_BUSOFF);
}

#[test]
fn a_full_queue_is_reported_at_once() {
    let (mut io, _peer) = pair(true);
    let frame = RawFrame::from_payload(0x080, true, &[]).expect("empty");
    // Nobody reads the peer: the socket buffer fills and the send must fail, not block.
    let mut sent = 0_u32;
    let result = loop {
        match io.send(&frame) {
            Ok(()) => sent += 1,
            Err(e) => break e,
        }
        assert!(sent < 1_000_000, "the queue never filled");
    };
    assert_eq!(result, SendError::QueueFull);
    assert!(sent > 0);
}

#[test]
fn the_wait_ends_at_the_deadline_or_when_a_frame_comes() {
    let (mut io, peer) = pair(true);
    let start = io.now_ns();
    let deadline = start + 2_000_000;
    io.wait_until(deadline).expect("ppoll");
    assert!(
        io.now_ns() >= deadline,
        "ppoll returned before its timeout with nothing to read"
    );
    let mut frame = canfd_frame_default();
    frame.can_id = 0x710;
    frame.len = 1;
    frame.data[0] = 5;
    peer.write_frame(&CanFdFrame::from(frame))
        .expect("peer write");
    // A frame is there: the wait returns at once (the deadline is an hour away).
    io.wait_until(io.now_ns() + 3_600_000_000_000)
        .expect("ppoll");
    assert!(matches!(io.try_recv(), Ok(Some(Received::Frame(_)))));
    // A deadline already past returns at once too.
    io.wait_until(start).expect("no wait");
}

#[test]
fn send_receive_and_wait_do_not_allocate() {
    let (mut io, peer) = pair(true);
    let frame = RawFrame::from_payload(0x220, true, &[0; 12]).expect("12 bytes");
    let mut reply = canfd_frame_default();
    reply.can_id = 0x190;
    reply.len = 12;
    reply.flags = libc::CANFD_FDF as u8;
    let reply = CanFdFrame::from(reply);
    // Warm up (first use of thread-locals and the like).
    io.send(&frame).expect("send");
    let _ = peer.read_raw_frame();
    let n = allocations_in(|| {
        for _ in 0..10_000 {
            io.send(&frame).expect("send");
            let _ = peer.read_raw_frame();
            peer.write_frame(&reply).expect("peer write");
            io.wait_until(io.now_ns() + 1_000_000).expect("ppoll");
            assert!(matches!(io.try_recv(), Ok(Some(_))));
            assert_eq!(io.try_recv(), Ok(None));
        }
    });
    assert_eq!(n, 0, "the socket path allocated {n} times in 10000 cycles");
}

#[test]
fn frames_carry_the_kernels_receive_timestamp_on_the_monotonic_clock() {
    let (mut io, peer) = pair(true);
    assert!(io.kernel_timestamps(), "SO_TIMESTAMPNS is on");
    let before = io.now_ns();
    let mut tpdo = canfd_frame_default();
    tpdo.can_id = 0x190;
    tpdo.len = 12;
    tpdo.flags = libc::CANFD_FDF as u8;
    peer.write_frame(&CanFdFrame::from(tpdo))
        .expect("peer write");
    std::thread::sleep(std::time::Duration::from_millis(20));
    let Ok(Some(Received::Frame(got))) = io.try_recv() else {
        panic!("a data frame")
    };
    let after = io.now_ns();
    assert_eq!(got.id, 0x190);
    let stamp = io.last_rx_timestamp_ns().expect("a receive timestamp");
    // Stamped when the kernel queued it, 20 ms before it was read (clock conversion: < 1 ms).
    assert!(stamp + 1_000_000 >= before, "{stamp} vs {before}");
    assert!(
        stamp + 15_000_000 <= after,
        "stamped at reception, not when read: {} ms before the read",
        (after - stamp) as f64 * 1e-6
    );
    // Classic frames too.
    let (mut io, peer) = pair(false);
    let frame =
        socketcan::CanErrorFrame::new_error(libc::CAN_ERR_BUSOFF, &[]).expect("error frame");
    peer.write_frame(&frame).expect("peer write");
    assert!(matches!(io.try_recv(), Ok(Some(Received::Error(_)))));
    assert!(io.last_rx_timestamp_ns().is_some());
}
