#!/bin/sh
# Prepares what the CAN VM test boots, under the cache folder CACHE (reused when present):
#   - installs the Debian packages it needs when they are missing (qemu-system-x86 for the VM,
#     busybox-static for the guest's init, kmod for depmod, systemd for the units' guest, which
#     boots the host's systemd, iproute2 for ip and ss in the guests);
#   - downloads Debian's kernel image package (the one linux-image-amd64 depends on) and
#     unpacks it: CACHE/kernel/<package>/ (boot/vmlinuz-*, lib/modules/*);
#   - builds CACHE/initramfs-<version>.cpio.gz: busybox, the modules the test needs
#     (virtio PCI, 9p over virtio, can, can-raw, can-dev, vcan, vxcan) with a modules.dep
#     from depmod, and tests/vm/init as /init.
# Prints two lines: the kernel image path and the initramfs path.
# Usage: prepare.sh CACHE
set -eu

mkdir -p "$1"
CACHE=$(cd "$1" && pwd)
HERE=$(cd "$(dirname "$0")" && pwd)
say() { echo "can-vm: $*" >&2; }
fail() { echo "can-vm: ERROR: $*" >&2; exit 3; }

installed() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q "install ok installed"; }

install_packages() {
    missing=""
    for p in qemu-system-x86 busybox-static kmod systemd iproute2; do
        installed "$p" || missing="$missing $p"
    done
    [ -z "$missing" ] && return 0
    [ "$(id -u)" = 0 ] || fail "the packages$missing are missing and this is not root: install them (apt-get install$missing) or run the test as root"
    command -v apt-get >/dev/null || fail "the packages$missing are missing and there is no apt-get on this machine"
    say "installing$missing"
    apt-get update -qq >&2 || fail "apt-get update failed: is the package registry reachable?"
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $missing >&2 \
        || fail "apt-get install$missing failed"
}

# The unpacked kernel package in the cache, or a fresh download of the current one.
kernel_dir() {
    for d in "$CACHE"/kernel/linux-image-*-amd64; do
        if [ -d "$d/lib/modules" ] && ls "$d"/boot/vmlinuz-* >/dev/null 2>&1; then
            echo "$d"
            return 0
        fi
    done
    command -v apt-cache >/dev/null || fail "no kernel in $CACHE/kernel and no apt-cache to find one"
    pkg=$(apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-[0-9]/ { print $2; exit }')
    if [ -z "$pkg" ]; then
        [ "$(id -u)" = 0 ] && apt-get update -qq >&2
        pkg=$(apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-[0-9]/ { print $2; exit }')
    fi
    [ -n "$pkg" ] || fail "apt-cache depends linux-image-amd64 names no kernel image package"
    say "downloading $pkg (about 70 MB, once)"
    mkdir -p "$CACHE/download" "$CACHE/kernel"
    (cd "$CACHE/download" && apt-get -o APT::Sandbox::User=root download "$pkg" >&2) || fail "apt-get download $pkg failed: is the package registry reachable?"
    deb=$(ls "$CACHE"/download/"$pkg"_*.deb | head -n 1)
    rm -rf "$CACHE/kernel/$pkg.partial"
    dpkg -x "$deb" "$CACHE/kernel/$pkg.partial" || fail "dpkg -x $deb failed"
    prune "$CACHE/kernel/$pkg.partial"
    mv "$CACHE/kernel/$pkg.partial" "$CACHE/kernel/$pkg"
    rm -f "$deb"
    echo "$CACHE/kernel/$pkg"
}

# Keeps what a guest can need of an unpacked kernel package (the image, the module lists, the
# virtio, 9p, CAN and traffic-control module folders): 400 MB down to a few.
prune() {
    d=$1
    for m in "$d"/lib/modules/*; do
        keep="$m/keep"
        mkdir -p "$keep"
        for sub in net/can drivers/net/can drivers/virtio net/9p fs/9p fs/netfs fs/fscache net/sched; do
            [ -d "$m/kernel/$sub" ] && mkdir -p "$keep/kernel/$(dirname "$sub")" && mv "$m/kernel/$sub" "$keep/kernel/$sub"
        done
        for f in "$m"/modules.builtin "$m"/modules.builtin.modinfo "$m"/modules.order; do
            [ -f "$f" ] && mv "$f" "$keep/"
        done
        find "$m" -mindepth 1 -maxdepth 1 ! -name keep -exec rm -rf {} +
        mv "$keep"/* "$m"/ && rmdir "$keep"
    done
    rm -rf "$d/usr" "$d/etc"
}

# The modules the guest loads, in load order (busybox modprobe resolves the order too).
MODULES="virtio_ring virtio virtio_pci_legacy_dev virtio_pci_modern_dev virtio_pci netfs fscache 9pnet 9pnet_virtio 9p can can-raw can-dev vcan vxcan"

build_initramfs() {
    kdir=$1 version=$2 out=$3
    root="$CACHE/initramfs.partial"
    rm -rf "$root"
    mkdir -p "$root/bin" "$root/lib/modules/$version" "$root/proc" "$root/sys" "$root/dev" "$root/mnt" "$root/results"
    cp /bin/busybox "$root/bin/busybox"
    for applet in sh mount umount mkdir modprobe insmod cat echo sleep chroot switch_root poweroff sync; do
        ln -s busybox "$root/bin/$applet"
    done
    mdir="$kdir/lib/modules/$version"
    for m in $MODULES; do
        f=$(find "$mdir/kernel" -name "$m.ko*" -o -name "$(echo "$m" | tr - _).ko*" | head -n 1)
        [ -n "$f" ] || fail "module $m is not in $kdir"
        rel=${f#"$mdir/"}
        mkdir -p "$root/lib/modules/$version/$(dirname "$rel")"
        cp "$f" "$root/lib/modules/$version/$rel"
    done
    # Debian compresses modules with xz; busybox modprobe loads .ko.xz only when built with
    # that support, so unpack them.
    find "$root/lib/modules" -name '*.ko.xz' -exec xz -d {} + 2>/dev/null || true
    for f in modules.builtin modules.builtin.modinfo modules.order; do
        [ -f "$mdir/$f" ] && cp "$mdir/$f" "$root/lib/modules/$version/"
    done
    depmod -b "$root" "$version" || fail "depmod failed"
    cp "$HERE/init" "$root/init"
    chmod 755 "$root/init"
    (cd "$root" && find . | busybox cpio -o -H newc 2>/dev/null | gzip -1 > "$out.partial") || fail "building the initramfs failed"
    mv "$out.partial" "$out"
    rm -rf "$root"
}

install_packages
KDIR=$(kernel_dir)
VMLINUZ=$(ls "$KDIR"/boot/vmlinuz-* | head -n 1)
VERSION=${VMLINUZ##*/vmlinuz-}
INITRD="$CACHE/initramfs-$VERSION.cpio.gz"
# Rebuilt when the init script is newer than the cached image.
if [ ! -s "$INITRD" ] || [ "$HERE/init" -nt "$INITRD" ] || [ "$0" -nt "$INITRD" ]; then
    say "building the initramfs for $VERSION"
    build_initramfs "$KDIR" "$VERSION" "$INITRD"
fi
echo "$VMLINUZ"
echo "$INITRD"
