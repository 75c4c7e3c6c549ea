//! The amplifier node's side of the emulator: it takes RPDOs (checking their counter), applies
//! them at SYNC or on arrival, and drops the command on its RPDO timeout.

use super::{DeviceAction, DeviceEmulator};
use crate::AXES;
use crate::can::codec::{CounterSequence, Emcy, ForceCommand, NmtState, Node};
use crate::can::config::AmplifierApply;

/// The EMCY the amplifier sends when its RPDO timeout expires: 0x8250, RPDO timeout (CiA
/// 301), error register: generic + communication.
pub const RPDO_TIMEOUT_EMCY: Emcy = Emcy {
    error_code: 0x8250,
    error_register: 0x11,
    manufacturer: [0; 5],
};

/// The EMCY the amplifier sends for an RPDO counter error: 0x8200, protocol error (CiA 301),
/// error register: generic + communication; manufacturer byte 0 is 0x01 (RPDO counter), bytes
/// 1 and 2 the counter expected and the one received.
pub const RPDO_COUNTER_EMCY: Emcy = Emcy {
    error_code: 0x8200,
    error_register: 0x11,
    manufacturer: [0x01, 0, 0, 0, 0],
};

impl DeviceEmulator {
    /// On a virtual interface (vcan, vxcan) a frame arrives the moment it is sent; a real bus
    /// takes its bits' time. With this, a command in `arrival` mode acts `wire_s` later than it
    /// arrived: pass the TPDO's and the RPDO's worst-case wire time, and the emulator is as
    /// late as the real bus (the TPDO's share: the daemon would have heard the sample later).
    pub fn add_wire_time(&mut self, wire_s: f64) {
        self.added_wire_s = if wire_s.is_finite() {
            wire_s.max(0.0)
        } else {
            0.0
        };
        self.report.added_wire_time_us = self.added_wire_s * 1e6;
    }

    /// When the amplifier's RPDO timeout expires, while it runs.
    pub(super) fn rpdo_deadline_ns(&self) -> Option<u64> {
        if self.silent || self.state(Node::Amplifier) != NmtState::Operational {
            return None;
        }
        self.last_rpdo_ns
            .map(|t| t.saturating_add(self.rpdo_timeout_ns))
    }

    /// The amplifier's RPDO timeout, if it expired by `now_ns`: zero force from now, the
    /// command dropped, EMCY 0x8250, and the next RPDO's counter taken as is.
    pub(super) fn check_rpdo_timeout(&mut self, now_ns: u64, out: &mut Vec<DeviceAction>) {
        if self
            .rpdo_deadline_ns()
            .is_none_or(|deadline| now_ns < deadline)
        {
            return;
        }
        self.last_rpdo_ns = None;
        self.rpdo_check.reset();
        self.report.rpdo_timeouts += 1;
        self.drop_command();
        self.emcy(&RPDO_TIMEOUT_EMCY, out);
    }

    /// The amplifier drops the command it holds: zero force from now (the start of the next
    /// tick of the plant), disabled.
    pub(super) fn drop_command(&mut self) {
        self.command = ForceCommand {
            force_n: [0.0; AXES],
            enable: false,
            counter: self.command.counter,
        };
        self.new_command = false;
        let now_s = self.plant.time_s();
        self.plant.schedule_force(now_s, [0.0; AXES]);
    }

    pub(super) fn emcy(&mut self, emcy: &Emcy, out: &mut Vec<DeviceAction>) {
        out.push(DeviceAction::Send(
            self.codec.encode_emcy(Node::Amplifier, emcy),
        ));
        self.report.emcys_sent += 1;
    }

    pub(super) fn on_rpdo(
        &mut self,
        mut command: ForceCommand,
        now_ns: u64,
        out: &mut Vec<DeviceAction>,
    ) {
        if self.state(Node::Amplifier) != NmtState::Operational {
            self.report.ignored_frames += 1;
            return;
        }
        let expected = self.rpdo_check;
        if self.rpdo_check.check(command.counter).is_err() {
            // Not the daemon's clean sequence (lost frames, a repeat, another master): this
            // command is not applied; zero force instead, and say so.
            self.report.rpdo_counter_errors += 1;
            let mut emcy = RPDO_COUNTER_EMCY;
            emcy.manufacturer[1] = expected
                .last()
                .map_or(0, |last| CounterSequence::PDO.successor(last));
            emcy.manufacturer[2] = command.counter;
            self.emcy(&emcy, out);
            command.force_n = [0.0; AXES];
            command.enable = false;
        }
        // The timeout guards a driving amplifier: a disabled command (zero force) arms nothing,
        // so the daemon's first, disabled RPDO at activation cannot time out before its loop
        // starts.
        self.last_rpdo_ns = command.enable.then_some(now_ns);
        self.report.rpdos_received += 1;
        self.report.rpdos_enabled += u64::from(command.enable);
        self.command = command;
        self.new_command = true;
        if self.apply == AmplifierApply::Arrival
            && let Some((sync_ns, sample_s)) = self.last_sync
        {
            let after_sync_s = now_ns.saturating_sub(sync_ns) as f64 * 1e-9 + self.added_wire_s;
            self.apply_command(
                sample_s + after_sync_s + self.processing_s,
                sample_s,
                after_sync_s,
            );
        }
    }

    /// Sync mode: the RPDO latched since the last SYNC (it answers that SYNC's sample) acts
    /// at this SYNC, whose sample is at plant time `sample_s`.
    pub(super) fn apply_latched_command(&mut self, now_ns: u64, sample_s: f64) {
        if self.apply == AmplifierApply::Sync
            && self.new_command
            && let Some((sync_ns, previous_sample_s)) = self.last_sync
        {
            let clock_delay_s = now_ns.saturating_sub(sync_ns) as f64 * 1e-9;
            self.apply_command(
                sample_s + self.processing_s,
                previous_sample_s,
                clock_delay_s,
            );
        }
    }

    /// The amplifier outputs the current command from plant time `at_s` on (zero force unless
    /// operational and enabled); `sample_s` is the plant time of the sample it answers, and
    /// `clock_delay_s` the delay measured on the clock.
    pub(super) fn apply_command(&mut self, at_s: f64, sample_s: f64, clock_delay_s: f64) {
        let drive = self.state(Node::Amplifier) == NmtState::Operational && self.command.enable;
        let force = if drive {
            self.command.force_n
        } else {
            [0.0; AXES]
        };
        self.plant.schedule_force(at_s, force);
        self.report.actuation_delay_us.push((at_s - sample_s) * 1e6);
        self.report
            .actuation_delay_clock_us
            .push((clock_delay_s + self.processing_s) * 1e6);
    }
}
