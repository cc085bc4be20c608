#!/usr/bin/env bash
# Prepares a fresh Raspberry Pi OS image for a Mimikry spotter: what
# Appendix A of the thesis did by hand. Idempotent: every step looks first
# and changes only what is missing. Run on the Pi as root (sudo).
#
#   sudo ./prepare-pi.sh [--dry-run] [--user NAME] [--ssh-key FILE] [--boot-config FILE]
#
#   --dry-run        print every step and what it would change; change nothing
#   --user NAME      the account that runs the spotter (default: $SUDO_USER or pi)
#   --ssh-key FILE   a public key to add to that account's authorized_keys
#   --boot-config F  the firmware config (default: /boot/firmware/config.txt,
#                    or /boot/config.txt on older images)
#   --root DIR       prepare a mounted SD card image below DIR instead of this
#                    system (files, groups and services of the image)
set -euo pipefail

dry_run=0
user="${SUDO_USER:-pi}"
ssh_key=""
boot_config=""
root=""

usage() { sed -n '2,17p' "$0" | sed 's/^# \{0,1\}//'; }

while [ $# -gt 0 ]; do
    case "$1" in
        --dry-run) dry_run=1 ;;
        --user) user="${2:?--user needs a name}"; shift ;;
        --ssh-key) ssh_key="${2:?--ssh-key needs a file}"; shift ;;
        --boot-config) boot_config="${2:?--boot-config needs a file}"; shift ;;
        --root) root="${2:?--root needs a directory}"; shift ;;
        -h|--help) usage; exit 0 ;;
        *) echo "prepare-pi.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
    esac
    shift
done

if [ -z "$boot_config" ]; then
    if [ -f "$root/boot/firmware/config.txt" ]; then
        boot_config="/boot/firmware/config.txt"
    else
        boot_config="/boot/config.txt"
    fi
fi

step() { echo "== $*"; }
# do_or_say DESCRIPTION COMMAND...: runs the command, or prints it in a dry run.
do_or_say() {
    local what="$1"
    shift
    if [ "$dry_run" -eq 1 ]; then
        echo "   would $what: $*"
    else
        echo "   $what"
        "$@"
    fi
}

# ensure_line FILE LINE: appends LINE to FILE unless it is there already.
ensure_line() {
    local file="$root$1" line="$2"
    if [ -f "$file" ] && grep -qxF -- "$line" "$file"; then
        echo "   ok: $1 has '$line'"
    elif [ "$dry_run" -eq 1 ]; then
        echo "   would add '$line' to $1"
    else
        echo "   adding '$line' to $1"
        mkdir -p "$(dirname "$file")"
        printf '%s\n' "$line" >> "$file"
    fi
}

if [ "$dry_run" -eq 0 ] && [ -z "$root" ] && [ "$(id -u)" -ne 0 ]; then
    echo "prepare-pi.sh: run as root (sudo), or with --dry-run to see the steps" >&2
    exit 1
fi

step "camera: the legacy stack with the bcm2835-v4l2 driver (thesis, Pi 3 B+)"
ensure_line "$boot_config" "start_x=1"
ensure_line "$boot_config" "gpu_mem=128"
ensure_line "$boot_config" "camera_auto_detect=0"
ensure_line "/etc/modules" "bcm2835-v4l2"
ensure_line "/etc/modprobe.d/mimikry.conf" "options bcm2835-v4l2 max_video_width=1640 max_video_height=1232"
echo "   note: images without the legacy stack (Bookworm) use libcamera: run the"
echo "   spotter through libcamerify instead (spotter/README.md)"

step "I2C for the Bright Pi LED board (SC620 at 0x70 on /dev/i2c-1)"
ensure_line "$boot_config" "dtparam=i2c_arm=on"
ensure_line "/etc/modules" "i2c-dev"

# Commands that act on the image's system when --root is given.
usermod_() { if [ -n "$root" ]; then usermod --root "$root" "$@"; else usermod "$@"; fi; }
systemctl_enable_ssh() {
    if [ -n "$root" ]; then systemctl --root="$root" enable ssh; else systemctl enable --now ssh; fi
}
in_group() {
    local members
    members="$(grep -E "^$2:" "$root/etc/group" 2>/dev/null | cut -d: -f4)"
    printf '%s\n' "$members" | tr ',' '\n' | grep -qx "$1"
}

step "user $user in the groups video and i2c"
for group in video i2c; do
    if in_group "$user" "$group"; then
        echo "   ok: $user is in $group"
    else
        do_or_say "add $user to $group" usermod_ -aG "$group" "$user"
    fi
done

step "SSH"
if [ -n "$ssh_key" ]; then
    if [ ! -r "$ssh_key" ]; then
        echo "prepare-pi.sh: --ssh-key $ssh_key: cannot read it" >&2
        exit 1
    fi
    key_line="$(head -n 1 "$ssh_key")"
    home_dir="$(grep -E "^$user:" "$root/etc/passwd" 2>/dev/null | cut -d: -f6 || true)"
    home_dir="${home_dir:-/home/$user}"
    ensure_line "$home_dir/.ssh/authorized_keys" "$key_line"
else
    echo "   no --ssh-key given: authorized_keys left as they are"
fi
if [ -e "$root/etc/systemd/system/multi-user.target.wants/ssh.service" ] \
    || [ -e "$root/etc/systemd/system/sshd.service" ]; then
    echo "   ok: ssh is enabled"
else
    do_or_say "enable the SSH server" systemctl_enable_ssh
fi

step "the spotter's runtime libraries (OpenCV 4.6: core, imgproc, features2d, calib3d)"
missing=()
for package in libopencv-core406 libopencv-imgproc406 libopencv-features2d406 libopencv-calib3d406; do
    if dpkg-query --admindir="$root/var/lib/dpkg" -W -f='${Status}' "$package" 2>/dev/null \
        | grep -q "install ok installed"; then
        echo "   ok: $package is installed"
    else
        missing+=("$package")
    fi
done
if [ "${#missing[@]}" -gt 0 ]; then
    if [ -n "$root" ]; then
        # apt does not install into a mounted image: after the first boot.
        echo "   on the Pi after its first boot: sudo apt-get install ${missing[*]}"
    else
        do_or_say "install ${missing[*]}" apt-get install -y --no-install-recommends "${missing[@]}"
    fi
fi

step "done$( [ "$dry_run" -eq 1 ] && echo ' (dry run: nothing changed)' ); reboot for the camera and I2C settings"
