#!/bin/sh
# Boots the CAN test guest: qemu with software emulation (KVM hangs on this machine kind), the
# host's root shared read-only over 9p and RESULTS shared writable (security_model=none: files
# the guest's root writes need no chown on the host, so this works without root too); the guest runs
# tests/vm/guest.sh over RESULTS/scenarios.sh and powers off. qemu's console goes to
# RESULTS/console.log. Exits with qemu's status (124: it ran out of TIMEOUT seconds).
# Usage: run-vm.sh CACHE RESULTS [TIMEOUT_S [GUEST [KERNEL_ARGS]]]: GUEST is the script the
# guest runs (default tests/vm/guest.sh), KERNEL_ARGS more of the kernel's command line (the
# units' guest: lathe_systemd=1 systemd.unit=...).
set -eu
CACHE=$1
RESULTS=$2
TIMEOUT_S=${3:-300}
HERE=$(cd "$(dirname "$0")" && pwd)
GUEST=${4:-$HERE/guest.sh}
KERNEL_ARGS=${5:-}

set -- $("$HERE/prepare.sh" "$CACHE")
VMLINUZ=$1
INITRD=$2
command -v qemu-system-x86_64 >/dev/null || { echo "can-vm: ERROR: qemu-system-x86_64 is missing" >&2; exit 3; }

echo "can-vm: booting $VMLINUZ (tcg), results in $RESULTS" >&2
status=0
timeout --kill-after=10 "$TIMEOUT_S" qemu-system-x86_64 \
    -accel tcg -m 1024 -smp 2 -nographic -no-reboot -nic none \
    -kernel "$VMLINUZ" -initrd "$INITRD" \
    -append "console=ttyS0 panic=-1 quiet lathe_guest=$GUEST lathe_results=$RESULTS $KERNEL_ARGS" \
    -virtfs local,path=/,mount_tag=hostroot,security_model=passthrough,readonly=on,multidevs=remap \
    -virtfs "local,path=$RESULTS,mount_tag=results,security_model=none,multidevs=remap" \
    < /dev/null > "$RESULTS/console.log" 2>&1 || status=$?
exit $status
