//! The listen before talk on the in-memory bus: a newcomer beside a running master (its frames
//! played into the newcomer's bus every period) refuses having sent nothing, and the running
//! master's amplifier keeps its command; without the listen it does not.

use super::super::SocketCanHal;
use crate::can::codec::{NmtCommand, NmtState, Node};
use crate::can::config::CanConfig;
use crate::can::device::{DeviceEmulator, DeviceFaults, still_plant_spec};
use crate::can::emulated_bus::{BusTiming, EmulatedBus};
use crate::can::io::{CanIo, ErrorFrame, Received, SendError};
use crate::can::session::CanSession;
use crate::can::{CanFault, MasterFrame, RawFrame};
use crate::{Command, ErrorKind, Hal, RtError, SetupError};

/// 2800 Hz in ns.
const TICK_NS: u64 = 357_143;

/// When the newcomer opens its socket, ns: the running master started its nodes before.
const START_NS: u64 = 1_000_000;

/// What the running master puts on the bus each period.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Master {
    /// Nothing (a quiet bus).
    None,
    /// SYNC, then an enabled RPDO (the SYNC cycle; the probe answers each SYNC).
    SyncCycle,
    /// An enabled RPDO only (a probe-timed master sends no SYNC).
    RpdosOnly,
    /// One NMT start of the amplifier, this far into the newcomer's life, ns.
    OneNmtAt(u64),
}

/// The newcomer's end of a bus on which another master runs: that master's frames go onto the
/// bus (to the nodes and, through the newcomer's filters, to it) on their schedule, and every
/// frame the newcomer sends is recorded with its time.
#[derive(Debug)]
struct BesideAMaster {
    bus: EmulatedBus,
    other: CanSession,
    master: Master,
    next_ns: u64,
    sent: Vec<(u64, RawFrame)>,
}

impl BesideAMaster {
    /// The bus of `config`, its nodes started and driven by the running master (unless
    /// `master` is `None`, or a lone NMT).
    fn new(config: &CanConfig, master: Master) -> Self {
        let device =
            DeviceEmulator::new(config, still_plant_spec(), DeviceFaults::default(), false)
                .expect("valid config");
        let other = CanSession::new(config).expect("valid config");
        let bus = EmulatedBus::new(
            device,
            config,
            Some(&other.receive_ids()),
            BusTiming::of(config, TICK_NS),
        );
        let mut io = BesideAMaster {
            bus,
            other,
            master,
            next_ns: 0,
            sent: Vec::new(),
        };
        if matches!(master, Master::SyncCycle | Master::RpdosOnly) {
            for node in [Node::Probe, Node::Amplifier] {
                let frame = io.other.nmt_frame(NmtCommand::Start, node);
                io.bus.inject(frame);
                io.other.nmt_sent();
            }
            // The master started its nodes before the newcomer's socket was open.
            while io.bus.now_ns() < START_NS {
                while io.bus.try_recv().expect("in memory").is_some() {}
                io.bus.wait_until(START_NS).expect("in memory");
            }
            io.next_ns = START_NS;
            io.play();
        }
        if let Master::OneNmtAt(at_ns) = master {
            io.next_ns = at_ns;
        }
        io
    }

    /// The running master's frames that are due.
    fn play(&mut self) {
        while self.bus.now_ns() >= self.next_ns {
            match self.master {
                Master::None => return,
                Master::SyncCycle | Master::RpdosOnly => {
                    if self.master == Master::SyncCycle {
                        self.bus.inject(self.other.sync_frame());
                        self.other.sync_sent();
                    }
                    let command = Command {
                        force_n: [3.0, -2.0],
                        enable: true,
                    };
                    let rpdo = self.other.rpdo_frame(&command).expect("a valid command");
                    self.bus.inject(rpdo);
                    self.other.rpdo_sent();
                    self.next_ns += TICK_NS;
                }
                Master::OneNmtAt(_) => {
                    let frame = self.other.nmt_frame(NmtCommand::Start, Node::Amplifier);
                    self.bus.inject(frame);
                    self.other.nmt_sent();
                    self.master = Master::None;
                }
            }
        }
    }

    fn device_report(&self) -> crate::can::device::DeviceReport {
        self.bus.device().lock().expect("not poisoned").report()
    }

    fn amplifier_state(&self) -> NmtState {
        self.bus
            .device()
            .lock()
            .expect("not poisoned")
            .state(Node::Amplifier)
    }
}

impl CanIo for BesideAMaster {
    fn send(&mut self, frame: &RawFrame) -> Result<(), SendError> {
        self.sent.push((self.bus.now_ns(), *frame));
        self.bus.send(frame)
    }

    fn send_error(&mut self, frame: &ErrorFrame) -> Result<(), SendError> {
        self.bus.send_error(frame)
    }

    fn try_recv(&mut self) -> Result<Option<Received>, i32> {
        self.bus.try_recv()
    }

    fn wait_until(&mut self, deadline_ns: u64) -> Result<(), i32> {
        let until = if self.master == Master::None {
            deadline_ns
        } else {
            deadline_ns.min(self.next_ns)
        };
        self.bus.wait_until(until)?;
        self.play();
        Ok(())
    }

    fn now_ns(&self) -> u64 {
        self.bus.now_ns()
    }
}

/// A newcomer on `io`, configured; its activation's result.
fn newcomer(
    config: &CanConfig,
    io: BesideAMaster,
) -> (SocketCanHal<BesideAMaster>, Result<(), SetupError>) {
    let mut hal = SocketCanHal::with_io(config, io).expect("valid config");
    hal.configure().expect("configure");
    let activated = hal.activate();
    (hal, activated)
}

fn foreign(frame: MasterFrame, id: u16) -> Option<RtError> {
    Some(RtError::from(CanFault::ForeignMaster { frame, id }))
}

/// The newcomer's activation failed on `frame` and it sent nothing, not even when stopped;
/// the running master's amplifier kept every command of its own.
fn assert_refused_silently(config: &CanConfig, master: Master, frame: MasterFrame, id: u16) {
    let (mut hal, activated) = newcomer(config, BesideAMaster::new(config, master));
    let e = activated.expect_err("refused beside another master");
    assert_eq!(e.rt_error(), foreign(frame, id), "{e}");
    assert_eq!(e.kind(), ErrorKind::BusIntruder);
    let text = e.to_string();
    assert!(text.contains("having sent nothing"), "{text}");
    assert!(
        text.contains("another master is driving the nodes"),
        "{text}"
    );
    // What the daemon does after a failed activation: a safe stop, deactivation.
    assert_eq!(hal.safe_stop(), Ok(()));
    let io = hal.io.take().expect("still open");
    assert!(io.sent.is_empty(), "sent {:?}", io.sent);
    let report = io.device_report();
    let theirs = io.other.stats();
    assert_eq!(
        report.frames_received,
        theirs.syncs_sent + theirs.rpdos_sent + theirs.nmt_sent,
        "the nodes received the running master's frames alone"
    );
    assert_eq!(report.rpdo_counter_errors, 0, "the running master's RPDOs");
    if master != Master::None && !matches!(master, Master::OneNmtAt(_)) {
        assert!(report.last_command_enabled, "still driving");
        assert_eq!(report.last_command_force_N, [3.0, -2.0]);
        assert_eq!(io.amplifier_state(), NmtState::Operational);
    }
}

#[test]
fn a_newcomer_beside_a_sync_cycle_master_refuses_having_sent_nothing() {
    let config = CanConfig::default();
    assert_refused_silently(&config, Master::SyncCycle, MasterFrame::Sync, 0x080);
    let (_, activated) = newcomer(&config, BesideAMaster::new(&config, Master::SyncCycle));
    let text = activated.expect_err("refused").to_string();
    // 100 ms of SYNC + RPDO every 357 us, and the probe's answers: all counted.
    assert!(
        text.contains("in its 100 ms listen it heard SYNC 280, RPDO 280, probe TPDO answering a SYNC 280, the first 0.1 ms in"),
        "{text}"
    );
    assert!(text.contains("CAN interface \"can0\""), "{text}");
}

#[test]
fn a_newcomer_beside_a_probe_timed_master_hears_its_rpdos() {
    let config = CanConfig::default();
    assert_refused_silently(&config, Master::RpdosOnly, MasterFrame::Rpdo, 0x220);
}

#[test]
fn one_nmt_command_late_in_the_window_is_heard() {
    let config = CanConfig::default();
    let window = SocketCanHal::with_io(&config, BesideAMaster::new(&config, Master::None))
        .expect("valid")
        .listen_window_ns();
    let late = window - 2 * TICK_NS;
    assert_refused_silently(&config, Master::OneNmtAt(late), MasterFrame::Nmt, 0x000);
}

#[test]
fn on_a_quiet_bus_the_first_frame_follows_the_whole_window() {
    let config = CanConfig::default();
    let (mut hal, activated) = newcomer(&config, BesideAMaster::new(&config, Master::None));
    activated.expect("a quiet bus");
    let window = hal.listen_window_ns();
    assert_eq!(
        window, 100_000_000,
        "the heartbeat period (no loop rate set)"
    );
    let io = hal.io.take().expect("open");
    let (first_ns, first) = io.sent.first().copied().expect("NMT start sent");
    assert_eq!(first.id, 0x000, "NMT start first");
    assert!(first_ns >= window, "first frame at {first_ns} ns");
    assert!(
        first_ns < window + TICK_NS,
        "the heartbeats came within the window: no wait after it ({first_ns} ns)"
    );
}

#[test]
fn the_window_is_three_loop_periods_when_they_are_longer_than_a_heartbeat_period() {
    let config = CanConfig::default();
    let mut hal =
        SocketCanHal::with_io(&config, BesideAMaster::new(&config, Master::None)).expect("valid");
    hal.set_loop_rate_hz(2800.0);
    assert_eq!(hal.listen_window_ns(), 100_000_000);
    hal.set_loop_rate_hz(20.0);
    assert_eq!(hal.listen_window_ns(), 150_000_000);
}

#[test]
fn without_the_listen_the_newcomer_stops_the_running_masters_amplifier() {
    // The old behaviour, which the VM test's switch brings back: the newcomer notices the
    // master only after its first frames, and those reach the running master's amplifier.
    let config = CanConfig {
        listen_before_talk: false,
        emulated_bus: true,
        ..CanConfig::default()
    };
    let (mut hal, activated) = newcomer(&config, BesideAMaster::new(&config, Master::SyncCycle));
    let e = activated.expect_err("still refused, later");
    assert_eq!(e.rt_error(), foreign(MasterFrame::Sync, 0x080), "{e}");
    let io = hal.io.take().expect("open");
    assert!(!io.sent.is_empty(), "it talked before it noticed");
    let report = io.device_report();
    assert!(report.rpdo_counter_errors >= 1, "{report:?}");
    assert!(
        !report.last_command_enabled,
        "the running master's command is gone"
    );
    assert_eq!(report.last_command_force_N, [0.0, 0.0]);
}
