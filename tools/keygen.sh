#!/bin/sh
# keygen.sh: writes the rig's command key: 32 random bytes from the kernel's CSPRNG
# (getrandom via /dev/urandom) as 64 hex digits, in a file only its owner can read
# (mode 0600), as common/pea_auth.h requires. Every node that signs (controller,
# tools) or verifies (daq_bridge, plant_sim) is given the same file with --key-file;
# copy it to the other hosts of a rig over a secure channel (scp), keeping mode 0600.
#
# usage: tools/keygen.sh [--force] [FILE]
#   FILE     default: $PEA_KEY_FILE, else ${XDG_CONFIG_HOME:-$HOME/.config}/pea-hil/command.key
#   --force  replace an existing key (nodes running with the old key must restart)
# An existing valid key is kept (set-up can call this every time). Exit 0 ok, 1 error.
set -eu

force=0
file=""
for arg in "$@"; do
    case "$arg" in
        --force) force=1 ;;
        -h|--help) sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        -*) echo "keygen.sh: unknown option $arg" >&2; exit 1 ;;
        *) file="$arg" ;;
    esac
done
if [ -z "$file" ]; then
    file="${PEA_KEY_FILE:-${XDG_CONFIG_HOME:-$HOME/.config}/pea-hil/command.key}"
fi

valid_key() {
    [ -f "$1" ] && [ "$(tr -d '\n' < "$1" | wc -c)" -eq 64 ] &&
        tr -d '\n' < "$1" | grep -Eq '^[0-9a-fA-F]{64}$'
}

if [ -e "$file" ] && [ "$force" -eq 0 ]; then
    if valid_key "$file"; then
        mode=$(stat -c %a "$file")
        if [ "$mode" != 600 ] && [ "$mode" != 400 ]; then
            chmod 600 "$file"
            echo "keygen.sh: $file had mode $mode; now 600"
        fi
        echo "keygen.sh: keeping the existing key $file (--force replaces it)"
        exit 0
    fi
    echo "keygen.sh: $file exists but is not a key (64 hex digits); --force replaces it" >&2
    exit 1
fi

dir=$(dirname "$file")
umask 077
mkdir -p "$dir"
tmp=$(mktemp "$dir/.command.key.XXXXXX")
trap 'rm -f "$tmp"' EXIT
od -An -tx1 -N32 /dev/urandom | tr -d ' \n' > "$tmp"
echo >> "$tmp"
valid_key "$tmp" || { echo "keygen.sh: could not read 32 random bytes" >&2; exit 1; }
chmod 600 "$tmp"
mv -f "$tmp" "$file"
trap - EXIT
echo "keygen.sh: wrote a new command key to $file (mode 600); give it to every node with --key-file $file"
