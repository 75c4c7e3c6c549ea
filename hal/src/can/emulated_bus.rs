//! [`EmulatedBus`]: an in-memory CAN bus whose far end is a [`DeviceEmulator`], as a
//! [`CanIo`] for the backend, with a simulated clock that keeps the bus's timing.
//!
//! It lets the whole SocketCAN backend (activation, SYNC/TPDO, RPDO, heartbeats, every fault)
//! run in ordinary tests on a machine without AF_CAN, deterministically. Time moves when the
//! backend waits (to the deadline it asks for, to the next frame's arrival, or to the device's
//! next heartbeat, whichever comes first), to the next period when the backend sends SYNC
//! (SYNCs are `tick_ns` apart unless the backend is late), and by the daemon's compute time
//! before each RPDO. Each frame takes its worst-case time on the wire
//! ([`super::bus_load`]) to arrive, both ways, so the device sees the RPDO as late as the bus
//! makes it. What the real kernel adds (filters, error-frame delivery, ENOBUFS) is covered by
//! the VM test.
//!
//! The emulator sits behind an `Arc<Mutex<_>>` so that a test can read its report and trace
//! while a control loop owns the backend; a test fake, not for production use. Queues are
//! allocated up front, so a steady-state cycle does not allocate.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};

use super::RawFrame;
use super::config::CanConfig;
use super::device::{DeviceAction, DeviceEmulator};
use super::io::{CanIo, ErrorFrame, Received, SendError};
use super::wire;

/// Frames the bus holds for the backend at most (more is a test bug: they are dropped).
const QUEUE_CAPACITY: usize = 256;

/// The timing the bus keeps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BusTiming {
    /// One control period: the time between SYNCs, ns.
    pub tick_ns: u64,
    /// The daemon's time from a TPDO's arrival to its RPDO, ns (added before each RPDO).
    pub compute_ns: u64,
    /// Whether frames take their time on the wire (false: they arrive at once).
    pub wire_time: bool,
}

impl BusTiming {
    /// The bus of `config` at `tick_ns` per period, with its wire times and the config's
    /// compute allowance as the daemon's compute time.
    pub fn of(config: &CanConfig, tick_ns: u64) -> Self {
        Self {
            tick_ns,
            compute_ns: u64::from(config.compute_allowance_us) * 1_000,
            wire_time: true,
        }
    }

    /// Frames arrive at once and the daemon computes in no time (protocol tests).
    pub fn instant(tick_ns: u64) -> Self {
        Self {
            tick_ns,
            compute_ns: 0,
            wire_time: false,
        }
    }
}

/// The backend's end of an in-memory bus to a [`DeviceEmulator`].
#[derive(Debug)]
pub struct EmulatedBus {
    device: Arc<Mutex<DeviceEmulator>>,
    receive_ids: Option<Vec<u32>>,
    sync_id: u32,
    rpdo_id: u32,
    fd: bool,
    nominal_bit_per_s: f64,
    data_bit_per_s: f64,
    timing: BusTiming,
    to_backend: VecDeque<(u64, Received)>,
    actions: Vec<DeviceAction>,
    clock_ns: u64,
    next_sync_ns: u64,
    transmit_blocked: bool,
    error_frames_refused: bool,
    last_rx_ns: Option<u64>,
    /// Frames dropped at the full queue to the backend (as the kernel's `SO_RXQ_OVFL`).
    dropped: u64,
}

impl EmulatedBus {
    /// A bus to `device` (booted here, at time 0) on the bus of `config`, keeping `timing`.
    /// `receive_ids`, when given, are the only data frames delivered to the backend (as the
    /// kernel's receive filters would).
    pub fn new(
        mut device: DeviceEmulator,
        config: &CanConfig,
        receive_ids: Option<&[u32]>,
        timing: BusTiming,
    ) -> Self {
        let mut actions = Vec::with_capacity(QUEUE_CAPACITY);
        if !device.has_probe_clock() {
            // A probe-timed probe keeps the loop period unless the test set its clock.
            device.set_probe_clock(timing.tick_ns, 0.0);
        }
        device.boot(0, &mut actions);
        let mut bus = EmulatedBus {
            device: Arc::new(Mutex::new(device)),
            receive_ids: receive_ids.map(<[u32]>::to_vec),
            sync_id: u32::from(config.sync_cob_id),
            rpdo_id: config.effective_rpdo_cob_id(),
            fd: config.fd,
            nominal_bit_per_s: f64::from(config.bitrate_bit_per_s),
            data_bit_per_s: f64::from(config.data_bitrate_bit_per_s),
            timing,
            to_backend: VecDeque::with_capacity(QUEUE_CAPACITY),
            actions,
            clock_ns: 0,
            next_sync_ns: 0,
            transmit_blocked: false,
            error_frames_refused: false,
            last_rx_ns: None,
            dropped: 0,
        };
        bus.deliver(0);
        bus
    }

    /// The emulator, shared (read its report and trace while the backend runs).
    pub fn device(&self) -> Arc<Mutex<DeviceEmulator>> {
        Arc::clone(&self.device)
    }

    /// From now on the bus refuses error frames (as an interface that does not take them
    /// from user space would), so the device falls back to an EMCY.
    pub fn refuse_error_frames(&mut self) {
        self.error_frames_refused = true;
    }

    /// A third node sends `frame` now (another master, a spoofing node): it reaches the
    /// backend (through its receive filter) after its time on the wire, and the device, which
    /// is on the same bus, receives it too.
    pub fn inject(&mut self, frame: RawFrame) {
        let now = self.clock_ns;
        self.deliver_frame(frame, now);
        let received_ns = now + self.wire_ns(&frame);
        let mut actions = std::mem::take(&mut self.actions);
        self.lock().on_frame(&frame, received_ns, &mut actions);
        self.actions = actions;
        self.deliver(received_ns);
    }

    /// The backend reads nothing until `until_ns` (its real-time set-up, a stall): the
    /// device's clock runs on and its frames queue up, those beyond the queue's capacity
    /// dropped as the kernel drops them.
    pub fn stall_reader_until(&mut self, until_ns: u64) {
        while self.clock_ns < until_ns {
            let next = self.lock().next_deadline_ns();
            self.clock_ns = next.max(self.clock_ns + 1).min(until_ns);
            self.run_device_to(self.clock_ns);
        }
    }

    /// Whether the device blocked the backend's transmit queue (the device's own frames still
    /// get through, as on the far end of a vxcan pair).
    pub fn transmit_blocked(&self) -> bool {
        self.transmit_blocked
    }

    fn lock(&self) -> MutexGuard<'_, DeviceEmulator> {
        // A poisoned lock means a test thread panicked; the emulator's state is still whole.
        self.device
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// The worst-case time of `frame` on the wire, ns (0 without wire timing).
    fn wire_ns(&self, frame: &RawFrame) -> u64 {
        if !self.timing.wire_time {
            return 0;
        }
        let len = frame.len;
        let bits = wire::frame_bits(len, self.fd);
        let data = if self.fd {
            self.data_bit_per_s
        } else {
            self.nominal_bit_per_s
        };
        (bits.duration_s(self.nominal_bit_per_s, data) * 1e9).round() as u64
    }

    /// Runs the device's pending actions, sent at `now_ns`: frames to the backend (arriving
    /// after their wire time), bus faults.
    fn deliver(&mut self, now_ns: u64) {
        let mut actions = std::mem::take(&mut self.actions);
        let mut refused = false;
        for action in actions.drain(..) {
            match action {
                DeviceAction::Send(frame) => self.deliver_frame(frame, now_ns),
                DeviceAction::SendError(_) if self.error_frames_refused => refused = true,
                DeviceAction::SendError(error) => self.push(now_ns, Received::Error(error)),
                DeviceAction::BlockTransmitQueue => self.transmit_blocked = true,
            }
        }
        if refused {
            self.lock().error_frame_refused(&mut actions);
        }
        self.actions = actions;
        if refused {
            self.deliver(now_ns);
        }
    }

    fn deliver_frame(&mut self, frame: RawFrame, sent_ns: u64) {
        let wanted = self
            .receive_ids
            .as_ref()
            .is_none_or(|ids| ids.contains(&frame.id));
        if wanted {
            let arrival = sent_ns + self.wire_ns(&frame);
            self.push(arrival, Received::Frame(frame));
        }
    }

    fn push(&mut self, arrival_ns: u64, received: Received) {
        if self.to_backend.len() < QUEUE_CAPACITY {
            self.to_backend.push_back((arrival_ns, received));
        } else {
            self.dropped += 1;
        }
    }

    /// Lets the device's clock run to `now_ns` (heartbeats).
    fn run_device_to(&mut self, now_ns: u64) {
        let mut actions = std::mem::take(&mut self.actions);
        self.lock().on_time(now_ns, &mut actions);
        self.actions = actions;
        self.deliver(now_ns);
    }
}

impl CanIo for EmulatedBus {
    fn send(&mut self, frame: &RawFrame) -> Result<(), SendError> {
        if self.transmit_blocked {
            return Err(SendError::QueueFull);
        }
        if frame.id == self.sync_id {
            // The next period starts (or now, when the backend is late).
            self.clock_ns = self.clock_ns.max(self.next_sync_ns);
            self.next_sync_ns = self.clock_ns + self.timing.tick_ns;
            self.run_device_to(self.clock_ns);
        } else if frame.id == self.rpdo_id {
            self.clock_ns += self.timing.compute_ns;
        }
        let received_ns = self.clock_ns + self.wire_ns(frame);
        let mut actions = std::mem::take(&mut self.actions);
        self.lock().on_frame(frame, received_ns, &mut actions);
        self.actions = actions;
        self.deliver(received_ns);
        Ok(())
    }

    fn send_error(&mut self, _frame: &ErrorFrame) -> Result<(), SendError> {
        Err(SendError::Io(libc::EINVAL))
    }

    fn try_recv(&mut self) -> Result<Option<Received>, i32> {
        match self.to_backend.front() {
            Some((arrival, _)) if *arrival <= self.clock_ns => {
                Ok(self.to_backend.pop_front().map(|(arrival, r)| {
                    // The bus's arrival time, as the kernel's receive timestamp.
                    self.last_rx_ns = Some(arrival);
                    r
                }))
            }
            _ => Ok(None),
        }
    }

    fn wait_until(&mut self, deadline_ns: u64) -> Result<(), i32> {
        let next_frame = self.to_backend.front().map(|(arrival, _)| *arrival);
        if next_frame.is_some_and(|t| t <= self.clock_ns) || deadline_ns <= self.clock_ns {
            return Ok(());
        }
        let next_beat = self.lock().next_deadline_ns();
        if next_beat <= self.clock_ns {
            // Due while the clock jumped (the daemon's compute time before an RPDO): now.
            self.run_device_to(self.clock_ns);
            return Ok(());
        }
        let mut until = deadline_ns;
        if let Some(t) = next_frame {
            until = until.min(t);
        }
        if next_beat > self.clock_ns {
            until = until.min(next_beat);
        }
        self.clock_ns = until;
        self.run_device_to(self.clock_ns);
        Ok(())
    }

    fn now_ns(&self) -> u64 {
        self.clock_ns
    }

    fn last_rx_timestamp_ns(&self) -> Option<u64> {
        self.last_rx_ns
    }

    fn receive_queue_drops(&self) -> u64 {
        self.dropped
    }
}
