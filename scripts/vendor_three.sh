#!/usr/bin/env bash
# Vendor three.js into web/static/vendor/three/ from npm at the pinned version: only the files
# the player needs (the module build, BVHLoader, OrbitControls) and the licence. The files are
# committed, so `avatar serve` needs neither npm nor the internet; run this only to move the pin.
#   scripts/vendor_three.sh [VERSION]
set -euo pipefail
cd "$(dirname "$0")/.."
version=${1:-0.187.0}
dest=web/static/vendor/three
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
(cd "$tmp" && npm pack --silent "three@$version" >/dev/null && tar xzf "three-$version.tgz")
src=$tmp/package
rm -rf "$dest"
mkdir -p "$dest/build" "$dest/examples/jsm/loaders" "$dest/examples/jsm/controls"
cp "$src/LICENSE" "$dest/LICENSE"
cp "$src/build/three.module.js" "$src/build/three.core.js" "$dest/build/"
cp "$src/examples/jsm/loaders/BVHLoader.js" "$dest/examples/jsm/loaders/"
cp "$src/examples/jsm/controls/OrbitControls.js" "$dest/examples/jsm/controls/"
echo "$version" >"$dest/VERSION"
echo "vendored three@$version into $dest:"
(cd "$dest" && find . -type f | sort | xargs sha256sum)
