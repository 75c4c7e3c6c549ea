#!/bin/sh
# The units' guest: both systemd units run under their hardening (system-call filters,
# namespaces, IP filter) with the host's systemd as PID 1 (tests/vm/init with lathe_systemd=1).
# The results folder $2 holds what tests/can_vm/units.rs staged: units.env (BIN, CONFIG,
# PYTHON, CLIENT), units/ (the two units, adjusted only where this guest differs, and the test's
# own target and service), passwd and group (the host's, with the lathe-avc user), client/ (the
# OPC UA client's certificate).
#
#   units-guest.sh prepare R   chrooted by init before systemd starts: writable /run (with the
#                              units), /tmp, /var; the lathe-avc user; the binary at
#                              /usr/local/bin/lathe-avc, as the shipped unit names it
#   units-guest.sh run R       as the test's oneshot service: vcan0, the device emulator, the
#                              daemon's unit, the gateway's unit, an OPC UA client, who may
#                              connect, both stopped; what happened lands in R/units.*
set -u
R=$2
. "$R/units.env"

now() { cut -d' ' -f1 /proc/uptime; }

prepare() {
    for dir in /tmp /var /run /usr/local/bin; do
        for path in "$R" "$0" "$BIN"; do
            case "$path/" in
                "$dir"/*) echo "units-guest: $path lies under $dir, on which this guest mounts a tmpfs: move the checkout"; return 1 ;;
            esac
        done
    done
    mount -t tmpfs -o mode=0755 run /run || return 1
    mkdir -p /run/systemd/system && cp "$R"/units/* /run/systemd/system/ || return 1
    mount -t tmpfs -o mode=1777 tmp /tmp || return 1
    mount -t tmpfs -o mode=0755 var /var || return 1
    mkdir -p -m 1777 /var/tmp && mkdir -p /var/lib /var/log /var/cache || return 1
    mount --bind "$R/passwd" /etc/passwd && mount --bind "$R/group" /etc/group || return 1
    mount -t tmpfs -o mode=0755 bin /usr/local/bin && touch /usr/local/bin/lathe-avc \
        && mount --bind "$BIN" /usr/local/bin/lathe-avc || return 1
    echo "units-guest: prepared"
}

# What systemd says of unit $1, one KEY=VALUE a line, into $R/units.$2.
show() {
    systemctl show -p ActiveState,SubState,Result,MainPID,ExecMainCode,ExecMainStatus,NRestarts "$1" > "$R/units.$2"
}

# The main process of unit $1: its /proc status (Seccomp, VmLck) and each thread's name,
# scheduling policy (field 41 of stat: 1 = SCHED_FIFO) and real-time priority (field 40).
inspect() {
    pid=$(systemctl show -p MainPID --value "$1")
    [ "$pid" -gt 0 ] || { echo "$1 has no main process" > "$R/units.$2.status"; return; }
    cat "/proc/$pid/status" > "$R/units.$2.status"
    for task in /proc/"$pid"/task/*; do
        echo "$(cat "$task/comm") $(cut -d')' -f2 "$task/stat" | awk '{ print $39, $38 }')"
    done > "$R/units.$2.threads"
}

# Whether a TCP connection to $1 port 4840 is accepted within 5 s: "HOST accepted" or
# "HOST refused: why".
connect() {
    "$PYTHON" -c '
import socket, sys
try:
    socket.create_connection((sys.argv[1], 4840), timeout=5).close()
    print(sys.argv[1], "accepted")
except OSError as e:
    print(sys.argv[1], "refused:", e)
' "$1"
}

run() {
    export PYTHONDONTWRITEBYTECODE=1
    echo "guest: kernel $(uname -r), $(nproc) CPUs, PID 1 is $(cat /proc/1/comm)"
    ip link add dev vcan0 type vcan && ip link set vcan0 up || return 1
    RUST_LOG=info "$BIN" can-device --iface vcan0 --config "$CONFIG" --realtime-priority 90 \
        --summary "$R/units.device.json" > "$R/units.device.log" 2>&1 &
    device=$!
    sleep 1
    echo "$(now) starting lathe-avc.service"
    systemctl start lathe-avc.service
    echo $? > "$R/units.daemon.start-rc"
    show lathe-avc.service daemon.started
    inspect lathe-avc.service daemon
    # The deliberate fault reset (SIGUSR1), as on the lathe.
    systemctl reload lathe-avc.service
    echo "$(now) starting lathe-avc-gateway.service"
    systemctl start lathe-avc-gateway.service
    echo $? > "$R/units.gateway.start-rc"
    # Until it listens (the design takes a few seconds in this guest), at most 120 s.
    t_end=$(( $(cut -d. -f1 /proc/uptime) + 120 ))
    while [ "$(cut -d. -f1 /proc/uptime)" -lt $t_end ] && ! ss -ltnH | grep -q ':4840 '; do
        sleep 1
    done
    show lathe-avc-gateway.service gateway.started
    inspect lathe-avc-gateway.service gateway
    echo "$(now) the OPC UA client"
    "$PYTHON" "$CLIENT" read --url opc.tcp://127.0.0.1:4840 --dir "$R/client" \
        > "$R/units.read.json" 2> "$R/units.client.log"
    echo $? > "$R/units.read-rc"
    # An address outside the gateway's IPAddressAllow= (TEST-NET-2), on this host.
    ip addr add 198.51.100.1/32 dev lo
    { connect 127.0.0.1; connect 198.51.100.1; } > "$R/units.connect"
    echo "$(now) stopping both"
    show lathe-avc.service daemon.before-stop
    show lathe-avc-gateway.service gateway.before-stop
    systemctl stop lathe-avc-gateway.service
    systemctl stop lathe-avc.service
    show lathe-avc.service daemon.stopped
    show lathe-avc-gateway.service gateway.stopped
    cp /var/lib/lathe-avc/last-run.json "$R/units.daemon.json"
    journalctl --no-pager -o short-monotonic -u lathe-avc.service -u lathe-avc-gateway.service \
        > "$R/units.journal"
    kill -TERM "$device"
    wait "$device"
    echo $? > "$R/units.device.rc"
    echo "$(now) done"
}

case "$1" in
    prepare) prepare ;;
    run) run ;;
    *) echo "usage: units-guest.sh prepare|run RESULTS" >&2; exit 2 ;;
esac
