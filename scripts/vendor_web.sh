#!/usr/bin/env bash
# Refresh the viewer's vendored browser libraries (web/vendor/) from the npm registry.
#
# The versions are pinned in scripts/vendor/package.json and package-lock.json (with the
# registry's integrity hashes); `npm ci` installs exactly those into a temporary directory.
# esbuild then bundles the parts of three.js the viewer imports (scripts/vendor/three-entry.js,
# with the orbit controls add-on) into one tree-shaken, minified ES module, and minifies
# uPlot's ES module, keeping their license comments. Each library's LICENSE is copied beside
# it and web/vendor/VERSIONS records what went in.
#
# The output is committed: building or testing gimbald never runs this (it needs node and npm).
# To upgrade: change the versions in scripts/vendor/package.json, run `npm install` there once
# to update the lock, run this script, look at the diff, run scripts/browser_test.sh.
set -euo pipefail
cd "$(dirname "$0")/.."

work=$(mktemp -d "${TMPDIR:-/tmp}/gimbald-vendor.XXXXXX")
trap 'rm -rf "$work"' EXIT
cp scripts/vendor/package.json scripts/vendor/package-lock.json scripts/vendor/*-entry.js "$work/"
(cd "$work" && npm ci --no-audit --no-fund >/dev/null)
nm="$work/node_modules"
esbuild() { "$nm/.bin/esbuild" "$@" --bundle --format=esm --minify --legal-comments=eof --target=es2020 --log-level=warning; }

out=web/vendor
rm -rf "$out"
mkdir -p "$out/three" "$out/uplot"

esbuild "$work/three-entry.js" --outfile="$out/three/three.min.js"
cp "$nm/three/LICENSE" "$out/three/LICENSE"

esbuild "$work/uplot-entry.js" --outfile="$out/uplot/uplot.min.js"
cp "$nm/uplot/dist/uPlot.min.css" "$out/uplot/"
cp "$nm/uplot/LICENSE" "$out/uplot/LICENSE"

node -e '
const lock = require(process.argv[1]);
const lines = ["# name version integrity (from scripts/vendor/package-lock.json, by scripts/vendor_web.sh)"];
for (const name of ["three", "uplot", "esbuild"]) {
  const p = lock.packages["node_modules/" + name];
  lines.push(`${name} ${p.version} ${p.integrity}`);
}
require("fs").writeFileSync(process.argv[2], lines.join("\n") + "\n");
' "$work/package-lock.json" "$out/VERSIONS"

echo "vendored into $out:"
cat "$out/VERSIONS"
find "$out" -type f | sort | xargs ls -l | awk '{print $5, $9}'
