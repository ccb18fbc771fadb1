#!/bin/sh
# /init (PID 1) of the vcan qemu guest; busybox sh. Built into the initramfs by run.sh.
#
# Sets up vcan0, mounts the project (tag "src") and the per-run job folder (tag "job")
# read-only over virtio-9p, runs /job/job.sh (written by run.sh: env + the pytest command),
# prints the result line and hands the exit status to the host through isa-debug-exit
# (port 0xf4: qemu then exits with (status << 1) | 1).  Never returns: if PID 1 exited the
# kernel would panic, which qemu (-no-reboot, panic=-1) reports as exit 0 = "no result".
export PATH=/usr/sbin:/usr/bin:/sbin:/bin
export HOME=/tmp TMPDIR=/tmp LANG=C.UTF-8

mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev
mkdir -p /dev/shm /dev/pts /tmp /src /job
mount -t tmpfs -o mode=1777 tmpfs /dev/shm
mount -t tmpfs -o mode=1777 tmpfs /tmp
mount -t devpts devpts /dev/pts 2>/dev/null
echo 1 > /proc/sys/kernel/sysrq 2>/dev/null

finish() {
    # $1 = status byte for isa-debug-exit (0..127)
    printf "\\$(printf %03o "$1")" | dd of=/dev/port bs=1 seek=244 count=1 2>/dev/null
    # only reached if the isa-debug-exit device is missing
    sleep 1
    echo o > /proc/sysrq-trigger
    poweroff -f
    while :; do sleep 60; done
}

setup_failed() {
    echo "VCAN-GUEST: setup failed: $*"
    finish 100
}

ip link set lo up
modprobe vcan || setup_failed "modprobe vcan"
modprobe can_raw || setup_failed "modprobe can_raw"
modprobe can_bcm || setup_failed "modprobe can_bcm"
ip link add dev vcan0 type vcan || setup_failed "ip link add vcan0"
ip link set vcan0 up || setup_failed "ip link set vcan0 up"

modprobe virtio_pci || setup_failed "modprobe virtio_pci"
modprobe 9pnet_virtio || setup_failed "modprobe 9pnet_virtio"
modprobe 9p || setup_failed "modprobe 9p"
opts=trans=virtio,version=9p2000.L,msize=262144,ro
mount -t 9p -o "$opts" src /src || setup_failed "mount 9p src"
mount -t 9p -o "$opts" job /job || setup_failed "mount 9p job"
[ -r /job/job.sh ] || setup_failed "no /job/job.sh"

echo "VCAN-GUEST: kernel $(uname -r); links: $(ls /sys/class/net | tr '\n' ' ')"
cd /src || setup_failed "cd /src"
sh /job/job.sh
rc=$?
if [ -r /job/nonce ]; then nonce=$(cat /job/nonce); else nonce=none; fi
if [ "$rc" -eq 0 ]; then
    echo "VCAN-GUEST-RESULT: PASS (exit 0) nonce=$nonce"
else
    echo "VCAN-GUEST-RESULT: FAIL (exit $rc) nonce=$nonce"
fi
[ "$rc" -gt 127 ] && rc=127
finish "$rc"
