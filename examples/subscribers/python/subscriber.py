#!/usr/bin/env python3
"""A third-party subscriber to lathe-avc's live telemetry, on iceoryx2's Python binding.

Prints each sample's sequence number, controller state, spindle speed and per-axis probe
displacement and chatter detector (flag, frequency, severity), notes each chatter episode's
start and end, counts the gaps in the sequence numbers, and prints a summary at the end (on
stderr; as JSON with `--summary-json FILE`). See README.md beside this file.
"""

import argparse
import ctypes
import json
import sys
import time

import iceoryx2 as iox2

from lathe_telemetry import (
    AXIS_NAMES,
    FLAG_CHATTER,
    TELEMETRY_SAMPLE_VERSION,
    TelemetrySample,
    state_name,
)

#: The service's subscriber_max_buffer_size (lathe_telemetry::service::SUBSCRIBER_BUFFER_SAMPLES).
MAX_BUFFER_SAMPLES = 8192


def chatter_text(axis):
    """An axis' chatter fields: `yes`/`no`, the detector's frequency and its severity."""
    flag = "yes" if axis.flags & FLAG_CHATTER else "no"
    return f"{flag}@{axis.chatter_frequency_hz:.0f}Hz/{axis.chatter_severity:.2f}"


class Chatter:
    """Chatter episodes per axis: FLAG_CHATTER set, then cleared, within one run."""

    def __init__(self):
        self.episodes = [0] * len(AXIS_NAMES)
        self.previous = None

    def observe(self, s):
        """Accounts for one sample; the notices of the episodes that start or end with it."""
        notes = []
        p = self.previous
        if p is not None and p.run_id == s.run_id:
            for i, name in enumerate(AXIS_NAMES):
                was = bool(p.axes[i].flags & FLAG_CHATTER)
                now = bool(s.axes[i].flags & FLAG_CHATTER)
                if now and not was:
                    self.episodes[i] += 1
                    a = s.axes[i]
                    notes.append(
                        f"chatter on the {name} axis: {a.chatter_frequency_hz:.0f} Hz, "
                        f"severity {a.chatter_severity:.1f} (seq {s.sequence})"
                    )
                elif was and not now:
                    a = p.axes[i]
                    notes.append(
                        f"chatter on the {name} axis ended: {a.chatter_frequency_hz:.0f} Hz, "
                        f"severity {a.chatter_severity:.1f} (seq {s.sequence})"
                    )
        elif p is None:
            # Already chattering when the subscriber attached: an episode too.
            for i, name in enumerate(AXIS_NAMES):
                if s.axes[i].flags & FLAG_CHATTER:
                    self.episodes[i] += 1
                    notes.append(f"chatter on the {name} axis (already at attach, seq {s.sequence})")
        self.previous = s
        return notes


class Gaps:
    """Sequence-gap accounting, as `lathe_telemetry::GapTracker` does it.

    Within one run of the publisher (`run_id`) `sequence` advances by exactly 1 per sample, so
    a jump is a loss; a new `run_id`, or a sequence that goes back, is a publisher restart.
    """

    def __init__(self):
        self.run_id = None
        self.next_sequence = 0
        self.first_sequence = None
        self.received = 0
        self.gaps = 0
        self.missing = 0
        self.restarts = 0
        self.duplicates = 0
        self.ranges = []

    def observe(self, run_id, sequence):
        """Accounts for one sample; returns the missing range `(first, last)` or None."""
        self.received += 1
        if self.run_id is None:
            self.run_id = run_id
            self.first_sequence = sequence
            self.next_sequence = sequence + 1
            return None
        if run_id != self.run_id or sequence + 1 < self.next_sequence:
            self.restarts += 1
            self.run_id = run_id
            self.next_sequence = sequence + 1
            return None
        if sequence < self.next_sequence:
            self.duplicates += 1
            return None
        expected = self.next_sequence
        self.next_sequence = sequence + 1
        if sequence == expected:
            return None
        self.gaps += 1
        self.missing += sequence - expected
        if len(self.ranges) < 1000:
            self.ranges.append((expected, sequence - 1))
        return (expected, sequence - 1)


def parse_args():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--service", default="lathe-avc/telemetry", help="iceoryx2 service name")
    p.add_argument(
        "--duration-s",
        type=float,
        help="stop this long after the first sample (default: until Ctrl-C)",
    )
    p.add_argument("--count", type=int, help="stop after this many samples")
    p.add_argument(
        "--timeout-s",
        type=float,
        help="give up when no sample arrived this long after the start",
    )
    p.add_argument(
        "--print-every",
        type=int,
        default=1,
        help="print one sample in N (0: none; the accounting sees every sample)",
    )
    p.add_argument(
        "--buffer",
        type=int,
        default=MAX_BUFFER_SAMPLES,
        help=f"subscriber buffer, samples (at most {MAX_BUFFER_SAMPLES})",
    )
    p.add_argument(
        "--poll-period-ms",
        type=float,
        default=1.0,
        help="sleep between two drains of the buffer, ms",
    )
    p.add_argument("--summary-json", help="write the summary to this file as JSON")
    return p.parse_args()


def open_service(node, name, deadline):
    """Opens the telemetry service, waiting (200 ms steps) until the daemon has created it."""
    service_name = iox2.ServiceName.new(name)
    while True:
        try:
            return node.service_builder(service_name).publish_subscribe(TelemetrySample).open()
        except iox2.PublishSubscribeOpenError as e:
            # Any error but "not there yet" is final: a layout mismatch shows up here.
            if not e.args or e.args[0] not in ("DoesNotExist", "InternalFailure", "ServiceInCorruptedState"):
                raise
        if deadline is not None and time.monotonic() > deadline:
            return None
        node.wait(iox2.Duration.from_millis(200))


def main():
    args = parse_args()
    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    # iceoryx2's built-in defaults, as the daemon uses (no search for a config file).
    node = iox2.NodeBuilder.new().config(iox2.config.default()).create(iox2.ServiceType.Ipc)
    start = time.monotonic()
    deadline = start + args.timeout_s if args.timeout_s is not None else None
    service = open_service(node, args.service, deadline)
    if service is None:
        print(f"error: no telemetry service {args.service!r} within {args.timeout_s} s", file=sys.stderr)
        return 1
    subscriber = service.subscriber_builder().buffer_size(min(args.buffer, MAX_BUFFER_SAMPLES)).create()
    print(f"attached to {args.service!r}", file=sys.stderr)

    gaps = Gaps()
    chatter = Chatter()
    out = sys.stdout
    every = args.print_every
    poll = iox2.Duration.from_nanos(int(args.poll_period_ms * 1e6))
    size = ctypes.sizeof(TelemetrySample)
    first_wall = None
    last_wall = None
    first = last = None
    version_warned = False
    interrupted = False
    max_batch = 0
    while True:
        now = time.monotonic()
        if first_wall is None and deadline is not None and now > deadline:
            break
        if first_wall is not None and args.duration_s is not None and now - first_wall >= args.duration_s:
            break
        if args.count is not None and gaps.received >= args.count:
            break
        batch = 0
        while args.count is None or gaps.received < args.count:
            sample = subscriber.receive()
            if sample is None:
                break
            batch += 1
            # One copy out of shared memory, then the sample goes back to the publisher.
            s = TelemetrySample.from_buffer_copy(ctypes.string_at(sample.payload_ptr, size))
            del sample
            if first_wall is None:
                first_wall = time.monotonic()
                first = s
            last = s
            if s.version != TELEMETRY_SAMPLE_VERSION and not version_warned:
                print(f"warning: sample layout version {s.version}, this file knows {TELEMETRY_SAMPLE_VERSION}", file=sys.stderr)
                version_warned = True
            gap = gaps.observe(s.run_id, s.sequence)
            if gap is not None:
                print(f"gap: sequence {gap[0]}..={gap[1]} ({gap[1] - gap[0] + 1} samples)", file=sys.stderr)
            for note in chatter.observe(s):
                print(note, file=sys.stderr)
            if every and gaps.received % every == 0:
                axes = " ".join(f"{AXIS_NAMES[i]}_m={s.axes[i].measured_m:+.4e}" for i in range(len(AXIS_NAMES)))
                chatters = " ".join(
                    f"{AXIS_NAMES[i]}_chatter={chatter_text(s.axes[i])}" for i in range(len(AXIS_NAMES))
                )
                out.write(
                    f"seq={s.sequence} state={state_name(s.state)} {axes} "
                    f"spindle_rpm={s.spindle_speed_rpm:.0f} {chatters}\n"
                )
        max_batch = max(max_batch, batch)
        last_wall = time.monotonic()
        try:
            node.wait(poll)
        except iox2.NodeWaitFailure:
            interrupted = True
            break
    out.flush()

    span_s = (last_wall - first_wall) if first_wall is not None and last_wall is not None else 0.0
    stamped_s = (last.timestamp_ns - first.timestamp_ns) / 1e9 if first is not None else 0.0
    summary = {
        "subscriber": "python",
        "service": args.service,
        "received": gaps.received,
        "gaps": gaps.gaps,
        "missing": gaps.missing,
        "restarts": gaps.restarts,
        "duplicates": gaps.duplicates,
        "first_sequence": gaps.first_sequence,
        "last_sequence": last.sequence if last is not None else None,
        "run_id": gaps.run_id,
        "decimation": last.decimation if last is not None else None,
        "loop_rate_hz": last.loop_rate_hz if last is not None else None,
        "ring_dropped": (last.dropped_samples - first.dropped_samples) if first is not None else 0,
        "wall_s": span_s,
        "rate_hz": gaps.received / span_s if span_s > 0 else 0.0,
        "sample_clock_s": stamped_s,
        "max_batch": max_batch,
        "interrupted": interrupted,
        "gap_ranges": gaps.ranges[:20],
        "chatter_episodes": dict(zip(AXIS_NAMES, chatter.episodes)),
    }
    print(
        f"received {gaps.received} samples in {span_s:.3f} s ({summary['rate_hz']:.1f}/s); "
        f"{gaps.missing} missing in {gaps.gaps} gaps; {gaps.restarts} publisher restarts",
        file=sys.stderr,
    )
    if args.summary_json:
        with open(args.summary_json, "w", encoding="utf-8") as f:
            json.dump(summary, f, indent=2)
            f.write("\n")
    if args.count is not None and gaps.received < args.count:
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
