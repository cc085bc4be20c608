#!/usr/bin/env bash
# Prepares a Raspberry Pi OS Bookworm or Trixie (64-bit) image for a
# Mimikry spotter: the camera through libcamera (rpicam-apps), I2C for the
# LED board, groups, SSH and the spotter's runtime libraries. Idempotent:
# every step looks first and changes only what is missing. Run on the Pi as
# root (sudo).
#
#   sudo ./prepare-pi.sh [--dry-run] [--user NAME] [--ssh-key FILE] [--camera SENSOR]
#
#   --dry-run        print every step and what it would change; change nothing
#   --user NAME      the account that runs the spotter (default: $SUDO_USER or pi)
#   --ssh-key FILE   a public key to add to that account's authorized_keys
#   --camera SENSOR  imx219 (camera v2, NoIR v2), imx708 (camera 3), imx296
#                    (global shutter): name the sensor instead of auto-detection
#   --release NAME   bookworm or trixie (default: the image's /etc/os-release)
#   --boot-config F  the firmware config (default: /boot/firmware/config.txt)
#   --root DIR       prepare a mounted SD card image below DIR instead of this
#                    system (files, groups and services of the image)
set -euo pipefail

dry_run=0
user="${SUDO_USER:-pi}"
ssh_key=""
camera=""
release=""
boot_config=""
root=""

usage() { sed -n '2,20p' "$0" | sed 's/^# \{0,1\}//'; }

while [ $# -gt 0 ]; do
    case "$1" in
        --dry-run) dry_run=1 ;;
        --user) user="${2:?--user needs a name}"; shift ;;
        --ssh-key) ssh_key="${2:?--ssh-key needs a file}"; shift ;;
        --camera) camera="${2:?--camera needs a sensor}"; shift ;;
        --release) release="${2:?--release needs a name}"; shift ;;
        --boot-config) boot_config="${2:?--boot-config needs a file}"; shift ;;
        --root) root="${2:?--root needs a directory}"; shift ;;
        -h|--help) usage; exit 0 ;;
        *) echo "prepare-pi.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
    esac
    shift
done

if [ -z "$release" ] && [ -r "$root/etc/os-release" ]; then
    release="$(sed -n 's/^VERSION_CODENAME=//p' "$root/etc/os-release" | tr -d '"')"
fi
case "$release" in
    bookworm) opencv=406 ;;
    trixie) opencv=410 ;;
    "") echo "prepare-pi.sh: cannot tell the release (no /etc/os-release): give --release bookworm|trixie" >&2; exit 1 ;;
    *) echo "prepare-pi.sh: $release is not Bookworm or Trixie; older images drive the camera through the legacy stack, which the spotter no longer uses" >&2; exit 1 ;;
esac
case "$camera" in
    ""|imx219|imx708|imx296) ;;
    *) echo "prepare-pi.sh: --camera $camera: expected imx219, imx708 or imx296" >&2; exit 2 ;;
esac

# Bookworm and Trixie keep the firmware config here (/boot/config.txt is
# only a pointer to it).
boot_config="${boot_config:-/boot/firmware/config.txt}"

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

# remove_line FILE LINE: removes LINE from FILE where it is.
remove_line() {
    local file="$root$1" line="$2"
    if [ -f "$file" ] && grep -qxF -- "$line" "$file"; then
        if [ "$dry_run" -eq 1 ]; then
            echo "   would remove '$line' from $1"
        else
            echo "   removing '$line' from $1"
            grep -vxF -- "$line" "$file" > "$file.mimikry-new" || true
            mv "$file.mimikry-new" "$file"
        fi
    fi
}

step "camera: libcamera on Raspberry Pi OS $release (the spotter's rpicam: source)"
if [ -n "$camera" ]; then
    ensure_line "$boot_config" "camera_auto_detect=0"
    ensure_line "$boot_config" "dtoverlay=$camera"
else
    remove_line "$boot_config" "camera_auto_detect=0"
    ensure_line "$boot_config" "camera_auto_detect=1"
fi
# What the thesis's legacy stack needed; Bookworm and Trixie have no such stack.
remove_line "$boot_config" "start_x=1"
remove_line "/etc/modules" "bcm2835-v4l2"
remove_line "/etc/modprobe.d/mimikry.conf" "options bcm2835-v4l2 max_video_width=1640 max_video_height=1232"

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

step "rpicam-apps and the spotter's runtime libraries (OpenCV ${opencv:0:1}.${opencv:1}: core, imgproc, features2d, calib3d; ZeroMQ)"
missing=()
for package in rpicam-apps-lite "libopencv-core$opencv" "libopencv-imgproc$opencv" \
    "libopencv-features2d$opencv" "libopencv-calib3d$opencv" libzmq5; do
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

if [ "$release" = trixie ]; then
    echo "   note: the cross-built spotter links OpenCV 4.6 (Bookworm's); on Trixie build it"
    echo "   on the Pi (deploy/README.md: apt-get install libopencv-dev clang libclang-dev,"
    echo "   cargo build --release -p spotter)"
fi

step "done$( [ "$dry_run" -eq 1 ] && echo ' (dry run: nothing changed)' ); reboot, then: rpicam-vid --list-cameras; spotter probe"
