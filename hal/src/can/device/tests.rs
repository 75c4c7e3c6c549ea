use super::*;
use crate::can::codec::{NmtCommand, ProbeSample};

fn frames(actions: &[DeviceAction]) -> Vec<RawFrame> {
    actions
        .iter()
        .filter_map(|a| match a {
            DeviceAction::Send(f) => Some(*f),
            _ => None,
        })
        .collect()
}

fn test_spec() -> SimPlantSpec {
    still_plant_spec()
}

fn started(faults: DeviceFaults) -> (DeviceEmulator, Codec) {
    let config = CanConfig::default();
    let codec = Codec::new(&config).expect("valid");
    let mut emu = DeviceEmulator::new(&config, test_spec(), faults, true).expect("valid");
    let mut out = Vec::new();
    emu.boot(0, &mut out);
    let boot = frames(&out);
    assert_eq!(boot.len(), 2, "two boot-up messages");
    assert_eq!(
        codec.decode(&boot[0]),
        Ok(Message::Heartbeat {
            node: Node::Probe,
            state: NmtState::BootUp
        })
    );
    out.clear();
    let start = codec.encode_nmt(NmtCommand::Start, 0).expect("valid");
    emu.on_frame(&start, 0, &mut out);
    assert_eq!(emu.state(Node::Probe), NmtState::Operational);
    assert_eq!(emu.state(Node::Amplifier), NmtState::Operational);
    (emu, codec)
}

/// 2800 Hz in ns.
const PERIOD_NS: u64 = 357_143;

/// SYNC number `emu.report().syncs`, at its period boundary.
fn sync(emu: &mut DeviceEmulator, codec: &Codec) -> Vec<DeviceAction> {
    let mut out = Vec::new();
    let now = emu.report().syncs * PERIOD_NS;
    emu.on_frame(&codec.encode_sync(None).expect("valid"), now, &mut out);
    out
}

fn rpdo_frame(codec: &Codec, force: f64, enable: bool, counter: u8) -> RawFrame {
    let c = ForceCommand {
        force_n: [force, 0.0],
        enable,
        counter,
    };
    codec.encode_rpdo(&c).expect("valid").frame
}

fn tpdo_counter(codec: &Codec, actions: &[DeviceAction]) -> Option<u8> {
    frames(actions).iter().find_map(|f| match codec.decode(f) {
        Ok(Message::Tpdo(s)) => Some(s.counter),
        _ => None,
    })
}

#[test]
fn each_sync_is_one_tick_and_one_tpdo() {
    let (mut emu, codec) = started(DeviceFaults::default());
    for k in 0..5_u8 {
        let out = sync(&mut emu, &codec);
        assert_eq!(tpdo_counter(&codec, &out), Some(k));
    }
    assert_eq!(
        emu.plant().tick(),
        4,
        "the first SYNC samples, each later one steps first"
    );
    assert_eq!(emu.report().ticks_without_new_rpdo, 4);
}

#[test]
fn in_sync_mode_a_command_acts_one_period_after_its_sample() {
    let (mut emu, codec) = started(DeviceFaults::default());
    sync(&mut emu, &codec); // SYNC 0: sample 0
    let mut out = Vec::new();
    emu.on_frame(&rpdo_frame(&codec, 50.0, true, 0), 100_000, &mut out);
    sync(&mut emu, &codec); // SYNC 1: the tick 0..1 ran; the command is latched now
    assert_eq!(
        emu.plant().last_truth()[0].actuator_force_n,
        0.0,
        "not before the next SYNC"
    );
    emu.on_frame(
        &rpdo_frame(&codec, 20.0, false, 1),
        PERIOD_NS + 100_000,
        &mut out,
    );
    sync(&mut emu, &codec); // SYNC 2: the tick 1..2 had 50 N from SYNC 1 + 20 us on
    let processing_s = 20e-6;
    let tick_s = 1.0 / 2800.0;
    let mean = 50.0 * (tick_s - processing_s) / tick_s;
    let got = emu.plant().last_truth()[0].actuator_force_n;
    assert!((got - mean).abs() < 1e-9, "{got} vs {mean}");
    sync(&mut emu, &codec); // the disabled command took over at SYNC 2 + 20 us
    let got = emu.plant().last_truth()[0].actuator_force_n;
    assert!((got - 50.0 * processing_s / tick_s).abs() < 1e-9, "{got}");
    emu.on_frame(&rpdo_frame(&codec, 0.0, false, 1), 4 * PERIOD_NS, &mut out);
    assert_eq!(
        emu.report().rpdo_counter_errors,
        1,
        "a repeated counter is counted"
    );
    let d = emu.report().actuation_delay_us;
    assert_eq!(d.count, 2);
    assert!(
        (d.min - (tick_s + processing_s) * 1e6).abs() < 1e-6,
        "{d:?}"
    );
    assert!((d.max - d.min).abs() < 1e-6, "{d:?}");
}

#[test]
fn in_arrival_mode_a_command_acts_when_it_arrives() {
    let config = CanConfig {
        amplifier_apply: AmplifierApply::Arrival,
        amplifier_processing_us: 30,
        ..CanConfig::default()
    };
    let codec = Codec::new(&config).expect("valid");
    let mut emu = DeviceEmulator::new(&config, still_plant_spec(), DeviceFaults::default(), false)
        .expect("valid");
    let mut out = Vec::new();
    emu.boot(0, &mut out);
    emu.on_frame(
        &codec.encode_nmt(NmtCommand::Start, 0).expect("valid"),
        0,
        &mut out,
    );
    sync(&mut emu, &codec); // sample 0 at t = 0
    emu.on_frame(&rpdo_frame(&codec, 50.0, true, 0), 150_000, &mut out);
    sync(&mut emu, &codec);
    // 50 N from 150 us + 30 us on, within the first tick.
    let tick_s = 1.0 / 2800.0;
    let want = 50.0 * (tick_s - 180e-6) / tick_s;
    let got = emu.plant().last_truth()[0].actuator_force_n;
    assert!((got - want).abs() < 1e-9, "{got} vs {want}");
    let d = emu.report().actuation_delay_us;
    assert_eq!(d.count, 1);
    assert!((d.mean - 180.0).abs() < 1e-6, "{d:?}");
    assert_eq!(emu.report().amplifier_apply, "arrival");
}

fn emcy_codes(codec: &Codec, actions: &[DeviceAction]) -> Vec<(u16, [u8; 5])> {
    frames(actions)
        .iter()
        .filter_map(|f| match codec.decode(f) {
            Ok(Message::Emcy { emcy, .. }) => Some((emcy.error_code, emcy.manufacturer)),
            _ => None,
        })
        .collect()
}

#[test]
fn the_rpdo_timeout_drops_the_command_with_an_emcy() {
    let (mut emu, codec) = started(DeviceFaults::default());
    sync(&mut emu, &codec);
    let mut out = Vec::new();
    emu.on_frame(&rpdo_frame(&codec, 50.0, true, 0), 100_000, &mut out);
    sync(&mut emu, &codec);
    sync(&mut emu, &codec);
    assert!(emu.plant().actuator_force_n()[0] > 49.0, "driving");
    let timeout_ns = u64::from(CanConfig::default().amplifier_rpdo_timeout_us) * 1_000;
    assert_eq!(emu.next_deadline_ns(), 100_000 + timeout_ns);
    emu.on_time(100_000 + timeout_ns - 1, &mut out);
    assert!(emcy_codes(&codec, &out).is_empty(), "not yet");
    emu.on_time(100_000 + timeout_ns, &mut out);
    assert_eq!(emcy_codes(&codec, &out), [(0x8250, [0; 5])]);
    let report = emu.report();
    assert_eq!(report.rpdo_timeouts, 1);
    assert!(!report.last_command_enabled);
    sync(&mut emu, &codec);
    assert_eq!(emu.plant().actuator_force_n(), [0.0, 0.0], "zero output");
    // Once: the timer runs again only from the next RPDO, whose counter is taken as is.
    out.clear();
    emu.on_time(u64::MAX / 2, &mut out);
    assert!(emcy_codes(&codec, &out).is_empty());
    emu.on_frame(&rpdo_frame(&codec, 0.0, false, 9), 10 * PERIOD_NS, &mut out);
    assert_eq!(emu.report().rpdo_counter_errors, 0);
}

#[test]
fn a_disabled_command_arms_no_rpdo_timeout() {
    let (mut emu, codec) = started(DeviceFaults::default());
    let mut out = Vec::new();
    emu.on_frame(&rpdo_frame(&codec, 0.0, false, 0), 0, &mut out);
    assert_eq!(
        emu.next_deadline_ns(),
        100_000_000,
        "only the next heartbeat"
    );
    emu.on_time(50_000_000, &mut out);
    assert!(emcy_codes(&codec, &out).is_empty());
}

#[test]
fn an_rpdo_counter_error_acts_as_zero_force_with_an_emcy() {
    let (mut emu, codec) = started(DeviceFaults::default());
    sync(&mut emu, &codec);
    let mut out = Vec::new();
    emu.on_frame(&rpdo_frame(&codec, 50.0, true, 0), 100_000, &mut out);
    sync(&mut emu, &codec);
    emu.on_frame(
        &rpdo_frame(&codec, 50.0, true, 2),
        PERIOD_NS + 100_000,
        &mut out,
    );
    assert_eq!(emcy_codes(&codec, &out), [(0x8200, [1, 1, 2, 0, 0])]);
    assert!(!emu.report().last_command_enabled);
    sync(&mut emu, &codec);
    sync(&mut emu, &codec);
    assert_eq!(emu.plant().actuator_force_n(), [0.0, 0.0]);
    // The sequence goes on from the value received.
    emu.on_frame(
        &rpdo_frame(&codec, 5.0, true, 3),
        3 * PERIOD_NS + 100_000,
        &mut out,
    );
    assert!(emu.report().last_command_enabled);
    assert_eq!(emu.report().rpdo_counter_errors, 1);
}

#[test]
fn an_nmt_reset_drops_the_amplifiers_command() {
    let (mut emu, codec) = started(DeviceFaults::default());
    sync(&mut emu, &codec);
    let mut out = Vec::new();
    emu.on_frame(&rpdo_frame(&codec, 50.0, true, 0), 100_000, &mut out);
    sync(&mut emu, &codec);
    out.clear();
    let reset = codec
        .encode_nmt(NmtCommand::ResetNode, 0x20)
        .expect("valid");
    emu.on_frame(&reset, PERIOD_NS + 1, &mut out);
    assert_eq!(
        frames(&out)
            .iter()
            .map(|f| codec.decode(f))
            .collect::<Vec<_>>(),
        [Ok(Message::Heartbeat {
            node: Node::Amplifier,
            state: NmtState::BootUp
        })]
    );
    assert_eq!(emu.state(Node::Amplifier), NmtState::PreOperational);
    assert_eq!(emu.state(Node::Probe), NmtState::Operational);
    let report = emu.report();
    assert!(!report.last_command_enabled);
    assert_eq!(report.last_command_force_N, [0.0, 0.0]);
    sync(&mut emu, &codec);
    sync(&mut emu, &codec);
    assert_eq!(emu.plant().actuator_force_n(), [0.0, 0.0]);
    // Restarted, it drives again only with a new RPDO.
    let start = codec.encode_nmt(NmtCommand::Start, 0x20).expect("valid");
    emu.on_frame(&start, 3 * PERIOD_NS + 1, &mut out);
    sync(&mut emu, &codec);
    assert_eq!(emu.plant().actuator_force_n(), [0.0, 0.0]);
}

#[test]
fn counters_start_at_zero_after_each_nmt_start() {
    let (mut emu, codec) = started(DeviceFaults::default());
    for _ in 0..5 {
        sync(&mut emu, &codec);
    }
    let mut out = Vec::new();
    emu.on_frame(
        &codec.encode_nmt(NmtCommand::Start, 0).expect("valid"),
        0,
        &mut out,
    );
    assert_eq!(tpdo_counter(&codec, &sync(&mut emu, &codec)), Some(0));
    // The amplifier takes the first counter after the start as is.
    emu.on_frame(&rpdo_frame(&codec, 1.0, true, 7), 6 * PERIOD_NS, &mut out);
    assert_eq!(emu.report().rpdo_counter_errors, 0);
}

#[test]
fn a_probe_not_operational_does_not_answer_sync() {
    let (mut emu, codec) = started(DeviceFaults::default());
    let mut out = Vec::new();
    emu.on_frame(
        &codec
            .encode_nmt(NmtCommand::EnterPreOperational, 0x10)
            .expect("valid"),
        0,
        &mut out,
    );
    assert_eq!(tpdo_counter(&codec, &sync(&mut emu, &codec)), None);
}

#[test]
fn a_spoofed_tpdo_goes_out_just_before_the_real_one() {
    let (mut emu, codec) = started(DeviceFaults {
        spoof_tpdo_after: Some(2),
        ..DeviceFaults::default()
    });
    sync(&mut emu, &codec);
    sync(&mut emu, &codec);
    let samples: Vec<ProbeSample> = frames(&sync(&mut emu, &codec))
        .iter()
        .filter_map(|f| match codec.decode(f) {
            Ok(Message::Tpdo(s)) => Some(s),
            _ => None,
        })
        .collect();
    assert_eq!(samples.len(), 2);
    assert_eq!(samples[0].counter, samples[1].counter);
    let offset = samples[0].displacement_m[0] - samples[1].displacement_m[0];
    assert!((offset - SPOOF_OFFSET_M).abs() < 1e-9, "{offset}");
}

#[test]
fn silent_after_n_stops_everything() {
    let (mut emu, codec) = started(DeviceFaults {
        silent_after: Some(3),
        ..DeviceFaults::default()
    });
    for _ in 0..3 {
        assert!(tpdo_counter(&codec, &sync(&mut emu, &codec)).is_some());
    }
    assert!(sync(&mut emu, &codec).is_empty());
    let mut out = Vec::new();
    emu.on_time(u64::MAX / 2, &mut out);
    assert!(out.is_empty(), "no heartbeat either");
    assert_eq!(emu.report().fault, Some(("silent", 3)));
}

#[test]
fn stale_counter_repeats_the_last_one() {
    let (mut emu, codec) = started(DeviceFaults {
        stale_counter_after: Some(2),
        ..DeviceFaults::default()
    });
    let counters: Vec<_> = (0..5)
        .map(|_| tpdo_counter(&codec, &sync(&mut emu, &codec)))
        .collect();
    assert_eq!(counters, [Some(0), Some(1), Some(1), Some(1), Some(1)]);
}

#[test]
fn bus_off_sends_an_error_frame_then_falls_silent() {
    let (mut emu, codec) = started(DeviceFaults {
        bus_off_after: Some(1),
        ..DeviceFaults::default()
    });
    sync(&mut emu, &codec);
    let out = sync(&mut emu, &codec);
    assert_eq!(out, [DeviceAction::SendError(BUS_OFF_ERROR_FRAME)]);
    assert!(sync(&mut emu, &codec).is_empty());
    let mut fallback = Vec::new();
    emu.error_frame_refused(&mut fallback);
    let emcy = frames(&fallback);
    assert!(matches!(
        codec.decode(&emcy[0]),
        Ok(Message::Emcy {
            node: Node::Amplifier,
            ..
        })
    ));
}

#[test]
fn heartbeat_loss_silences_only_the_amplifier() {
    let (mut emu, codec) = started(DeviceFaults {
        heartbeat_loss_after: Some(0),
        ..DeviceFaults::default()
    });
    assert!(
        tpdo_counter(&codec, &sync(&mut emu, &codec)).is_some(),
        "PDOs go on"
    );
    let mut out = Vec::new();
    emu.on_time(u64::MAX / 2, &mut out);
    let beats = frames(&out);
    assert_eq!(beats.len(), 1);
    assert_eq!(
        codec.decode(&beats[0]),
        Ok(Message::Heartbeat {
            node: Node::Probe,
            state: NmtState::Operational
        })
    );
}
