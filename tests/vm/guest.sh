#!/bin/sh
# Runs inside the CAN test guest, chrooted into the host's filesystem (read-only), with the
# results folder $1 writable. Sets up the kernel's CAN stack and runs the scenarios listed in
# $1/scenarios.sh: each one a `scenario NAME BUS SECONDS [can-device fault options...]` line,
# after BIN (the lathe-avc binary) and the configs are set there.
#
# A scenario: the bus (BUS = vcan: one vcan0 for both; vcan-probe: the same with the
# probe-timed config $PROBE_CONFIG; vxcan: the daemon on vxcan0, the
# emulator on vxcan1, so a qdisc on vxcan0 blocks only the daemon's frames), the emulator in
# the background, the daemon for SECONDS with --summary, then the emulator is stopped
# (SIGTERM: it writes its summary) and the bus removed. Everything lands in $1/NAME.*.
set -u
R=$1

mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
mkdir -p /dev/shm && mount -t tmpfs shm /dev/shm
# A writable /tmp and /run, unless the checkout or the results live under them: a tmpfs there
# would hide them (a CI checkout in /tmp). Then TMPDIR points into the results folder.
for dir in /tmp /run; do
    case "$R/" in
        "$dir"/*) ;;
        *) case "$0" in "$dir"/*) ;; *) mount -t tmpfs "${dir#/}" "$dir" ;; esac ;;
    esac
done
mkdir -p "$R/tmp" && export TMPDIR="$R/tmp"

now() { cut -d' ' -f1 /proc/uptime; }

bus_up() {
    case "$1" in
        vcan)
            ip link add dev vcan0 type vcan && ip link set vcan0 up
            DAEMON_IFACE=vcan0 DEVICE_IFACE=vcan0 CONFIG=$VCAN_CONFIG ;;
        vcan-probe)
            # The probe-timed cycle (configs/lathe-can.toml, its CAN clocks slowed down).
            ip link add dev vcan0 type vcan && ip link set vcan0 up
            DAEMON_IFACE=vcan0 DEVICE_IFACE=vcan0 CONFIG=$PROBE_CONFIG ;;
        vcan-chatter)
            # The SYNC cycle cutting with regeneration, telemetry on, for the gateway.
            ip link add dev vcan0 type vcan && ip link set vcan0 up
            DAEMON_IFACE=vcan0 DEVICE_IFACE=vcan0 CONFIG=$CHATTER_CONFIG ;;
        vxcan)
            # A pfifo on the daemon's end from the start: the emulator's --enobufs-after then
            # only changes its limit to 0, in place. Replacing a qdisc while frames flow swaps
            # in the noop qdisc for a moment, which drops a frame and reports success (NET_XMIT_CN):
            # a lost SYNC without ENOBUFS.
            ip link add vxcan0 type vxcan peer name vxcan1 && ip link set vxcan0 up && ip link set vxcan1 up \
                && tc qdisc add dev vxcan0 root pfifo limit 100
            DAEMON_IFACE=vxcan0 DEVICE_IFACE=vxcan1 CONFIG=$VXCAN_CONFIG ;;
    esac
}

bus_down() {
    case "$1" in
        vcan | vcan-probe | vcan-chatter) ip link del vcan0 ;;
        vxcan) ip link del vxcan0 ;;
    esac
}

# Brings bus $2 up and starts the device emulator on it for scenario $1 with the can-device
# options that follow (its files $R/$1.device.*); sets t0 and device. Returns 1 (and writes
# $R/$1.error) when the bus does not come up.
device_up() {
    name=$1 bus=$2
    shift 2
    t0=$(now)
    bus_up "$bus" || { echo "$name: the bus would not come up" > "$R/$name.error"; return 1; }
    # The emulator stands for the nodes' own hardware: above the daemon's FIFO priority (80),
    # so the daemon's real-time thread cannot hold back the probe's clock (a stalled emulator
    # sends the samples it owes in a burst, which the daemon rightly calls a lost clock).
    RUST_LOG=info "$BIN" can-device --iface "$DEVICE_IFACE" --config "$CONFIG" \
        --realtime-priority 90 \
        --summary "$R/$name.device.json" "$@" > "$R/$name.device.log" 2>&1 &
    device=$!
    # The daemon's activation waits up to heartbeat_timeout_ms for the nodes' heartbeats.
    sleep 1
}

# Stops the emulator (SIGTERM: it writes its summary) and keeps its exit code.
device_stop() {
    kill -TERM "$device"
    wait "$device"
    echo $? > "$R/$name.device.rc"
}

# Takes the bus down and records the scenario's time span.
bus_end() {
    bus_down "$bus"
    t1=$(now)
    echo "$t0 $t1" > "$R/$name.time"
}

scenario() {
    name=$1 bus=$2 seconds=$3
    shift 3
    echo "== $name ($bus, $seconds s): can-device $*"
    device_up "$name" "$bus" "$@" || return
    RUST_LOG=info "$BIN" run --config "$CONFIG" --duration "$seconds" \
        --summary "$R/$name.daemon.json" > "$R/$name.daemon.log" 2>&1
    echo $? > "$R/$name.daemon.rc"
    device_stop
    tc qdisc show dev "$DAEMON_IFACE" > "$R/$name.qdisc" 2>&1
    bus_end
    echo "   daemon exit $(cat "$R/$name.daemon.rc"), device exit $(cat "$R/$name.device.rc"), $t0 .. $t1 s"
}

# A second master on the bus: the device emulator (with the can-device options after
# B_CONFIG), daemon A, then (once A runs) daemon C on this machine (refused by the
# single-instance guard) and daemon B with config B_CONFIG as if on another machine (its own
# lock folder), which must listen, hear A on the bus and refuse before its first frame (with
# can.listen_before_talk = false in B_CONFIG: after it, and A latches). A runs until B is done
# and SECONDS more (at most 120 s), then gets SIGTERM.
# A's files are NAME.daemon.*, B's NAME.second.*, C's NAME.third.*.
second_daemon() {
    name=$1 bus=$2 seconds=$3 second_config=$4
    shift 4
    echo "== $name ($bus, $seconds s): a second daemon on the bus ($second_config), can-device $*"
    device_up "$name" "$bus" "$@" || return
    RUST_LOG=info "$BIN" run --config "$CONFIG" --duration 120 \
        --summary "$R/$name.daemon.json" > "$R/$name.daemon.log" 2>&1 &
    first=$!
    echo $first > "$R/$name.daemon.pid"
    # Until A runs: its log says so.
    i=0
    while [ $i -lt 100 ] && ! grep -q "controller state: Running" "$R/$name.daemon.log" 2>/dev/null; do
        sleep 0.1; i=$((i + 1))
    done
    RUST_LOG=info "$BIN" run --config "$CONFIG" --duration 2 > "$R/$name.third.log" 2>&1
    echo $? > "$R/$name.third.rc"
    mkdir -p "$R/$name-other-machine-locks"
    LATHE_AVC_LOCK_DIR="$R/$name-other-machine-locks" RUST_LOG=info "$BIN" run --config "$second_config" \
        --duration 2 > "$R/$name.second.log" 2>&1
    echo $? > "$R/$name.second.rc"
    sleep "$seconds"
    kill -TERM "$first"
    wait "$first"
    echo $? > "$R/$name.daemon.rc"
    device_stop
    bus_end
    echo "   daemon A exit $(cat "$R/$name.daemon.rc"), C (same machine) $(cat "$R/$name.third.rc"), B (another lock folder) $(cat "$R/$name.second.rc"), $t0 .. $t1 s"
}

# The conformance kit against the device emulator.
conformance() {
    name=$1 bus=$2
    echo "== $name ($bus): can-conformance against can-device"
    device_up "$name" "$bus" || return
    "$BIN" can-conformance --iface "$DAEMON_IFACE" --config "$CONFIG" --json \
        > "$R/$name.conformance.json" 2> "$R/$name.conformance.log"
    echo $? > "$R/$name.conformance.rc"
    device_stop
    bus_end
    echo "   can-conformance exit $(cat "$R/$name.conformance.rc"), $t0 .. $t1 s"
}

# Commissioning over the bus: the emulator plays the machine with the spindle stopped, and
# `commission --spindle-stopped` measures it (3 periods: the guest runs about 450 of the
# 2800 cycles a second); its report and files land in $R/NAME.out.
commission_run() {
    name=$1 bus=$2
    echo "== $name ($bus): commission against can-device --spindle-stopped"
    device_up "$name" "$bus" --spindle-stopped || return
    RUST_LOG=info "$BIN" commission --config "$CONFIG" --spindle-stopped --duration-s 4.4 --out "$R/$name.out" \
        --json > "$R/$name.report.json" 2> "$R/$name.daemon.log"
    echo $? > "$R/$name.daemon.rc"
    device_stop
    bus_end
    echo "   commission exit $(cat "$R/$name.daemon.rc"), device exit $(cat "$R/$name.device.rc"), $t0 .. $t1 s"
}

# Waits up to $3 s for a line matching the pattern $2 in file $1; 1 when none came.
wait_for_line() {
    i=0
    while [ $i -lt $(($3 * 10)) ]; do
        grep -q "$2" "$1" 2>/dev/null && return 0
        sleep 0.1; i=$((i + 1))
    done
    return 1
}

# Chatter through the gateway: the gateway ($CHATTER_CONFIG's [gateway], on loopback) and
# the asyncua client's `watch` ($PYTHON $CLIENT, subscribed before the cut starts), then the
# emulator cutting the depth ramp of the can-device options that follow and the daemon, until
# the client has seen a chatter start event and 2 s more (at most SECONDS). The files:
# NAME.gateway.log, NAME.watch.out (one JSON line per notification), NAME.watch.err, and the
# scenario's daemon and device files.
chatter_gateway() {
    name=$1 bus=$2 seconds=$3
    shift 3
    echo "== $name ($bus, at most $seconds s): the gateway and an asyncua client, can-device $*"
    ip link set lo up
    RUST_LOG=info "$BIN" gateway --config "$CHATTER_CONFIG" > "$R/$name.gateway.log" 2>&1 &
    gateway=$!
    PYTHONDONTWRITEBYTECODE=1 "$PYTHON" "$CLIENT" watch --url "$GATEWAY_URL" --dir "$R/client" \
        --seconds 100000 --node Radial.Chatter.Detected --node Tangential.Chatter.Detected \
        > "$R/$name.watch.out" 2> "$R/$name.watch.err" &
    watch=$!
    if ! wait_for_line "$R/$name.watch.out" '"subscribed": true' 300; then
        echo "$name: the client did not subscribe within 300 s" > "$R/$name.error"
        kill -TERM "$watch" "$gateway"; wait "$watch"; wait "$gateway"
        return
    fi
    echo "   client subscribed at $(now) s"
    device_up "$name" "$bus" "$@" || return
    RUST_LOG=info "$BIN" run --config "$CONFIG" --duration "$seconds" \
        --summary "$R/$name.daemon.json" > "$R/$name.daemon.log" 2>&1 &
    daemon=$!
    if wait_for_line "$R/$name.watch.out" '"event": "chatter on the' "$seconds"; then
        echo "   chatter event at $(now) s"
        sleep 2
    fi
    kill -TERM "$daemon"
    wait "$daemon"
    echo $? > "$R/$name.daemon.rc"
    device_stop
    kill -TERM "$watch"; wait "$watch"
    kill -TERM "$gateway"; wait "$gateway"
    echo $? > "$R/$name.gateway.rc"
    bus_end
    echo "   daemon exit $(cat "$R/$name.daemon.rc"), device exit $(cat "$R/$name.device.rc"), gateway exit $(cat "$R/$name.gateway.rc"), $t0 .. $t1 s"
}

echo "guest: kernel $(uname -r), $(nproc) CPUs"
. "$R/scenarios.sh"
echo "guest: done"
