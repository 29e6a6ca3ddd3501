#!/usr/bin/env bash
# Copy a study's checkpoint (finished, or the latest partial snapshot of a running one) into
# data/checkpoints/, compressed and verified, so that the next session (on a fresh machine)
# continues the run from it.
#
#   scripts/snapshot-checkpoint.sh CHECKPOINT NAME
#
# CHECKPOINT is the run's file (e.g. target/protocol/<study>/<group>/seed-S/checkpoints/
# prepared.partial.cbor); NAME is the committed file's name without .gz (e.g.
# n80000-p0.41-compress-dem-wall5-dt5e-4.research-dt5e-4.seed-2.prepared.partial.cbor).
#
# The study rewrites its checkpoint atomically (rename), so the copy taken here is always a
# whole file; it is copied first, then compressed from the copy, and the compressed file
# replaces the committed one only after it decompresses byte-identical to the copy. The
# checkpoint's own checksum is checked again by the study when it resumes. Prints the
# copy's modification time (UTC), which data/checkpoints/README.md should state, and the
# sizes. Updating the README's table and committing are left to the caller.
set -euo pipefail

if [ $# -ne 2 ]; then
    sed -n '2,17p' "$0" >&2
    exit 2
fi
src="$1"
name="${2%.gz}"
root="$(cd "$(dirname "$0")/.." && pwd)"
dest="$root/data/checkpoints/$name.gz"

[ -f "$src" ] || { echo "snapshot-checkpoint: no checkpoint at $src" >&2; exit 1; }
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
cp -p "$src" "$tmp/copy"
gzip -c "$tmp/copy" > "$tmp/copy.gz"
if ! gunzip -c "$tmp/copy.gz" | cmp -s - "$tmp/copy"; then
    echo "snapshot-checkpoint: the compressed copy does not decompress to the checkpoint; nothing replaced" >&2
    exit 1
fi
mkdir -p "$(dirname "$dest")"
mv "$tmp/copy.gz" "$dest.tmp"
mv "$dest.tmp" "$dest"
echo "snapshot-checkpoint: $dest"
echo "  checkpoint written $(date -u -r "$tmp/copy" '+%Y-%m-%d %H:%M UTC'), $(stat -c %s "$tmp/copy") bytes, $(stat -c %s "$dest") compressed"
