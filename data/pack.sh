#!/usr/bin/env bash
# Regenerates data/NAME.tar.xz (and the plain-text NAME.README.md /
# NAME.LICENSE beside it) from a data set folder NAME/, byte for byte the
# same each time: names sorted, owner 0:0, one fixed mtime, modes
# normalised (files 644, folders 755), GNU tar format, single-threaded xz -9e.
# The files inside are copied unchanged.
# Usage: bash data/pack.sh DATASET_DIR...    e.g. bash data/pack.sh /path/to/eflesh /path/to/japanese-vowels
set -euo pipefail
[ $# -ge 1 ] || { echo "usage: bash data/pack.sh DATASET_DIR..." >&2; exit 2; }
here="$(cd "$(dirname "$0")" && pwd)"
export LC_ALL=C
for src in "$@"; do
  src="$(cd "$src" && pwd)"
  name="$(basename "$src")"
  [ -f "$src/README.md" ] || { echo "pack.sh: $src has no README.md" >&2; exit 1; }
  tmp="$here/$name.tar.xz.tmp"
  tar -C "$(dirname "$src")" --format=gnu --sort=name --owner=0 --group=0 --numeric-owner \
      --mtime='2025-01-01 00:00:00Z' --mode='a+rX,u+w,go-w' -cf - "$name" | xz -9e -T1 -c > "$tmp"
  mv "$tmp" "$here/$name.tar.xz"
  install -m 644 "$src/README.md" "$here/$name.README.md"
  if [ -f "$src/LICENSE" ]; then install -m 644 "$src/LICENSE" "$here/$name.LICENSE"; fi
  echo "$name: $(stat -c %s "$here/$name.tar.xz") bytes, $(tar -tJf "$here/$name.tar.xz" | grep -vc '/$') files"
done
(cd "$here" && sha256sum ./*.tar.xz)
