#!/usr/bin/env bash
# Byte-identical outputs across a change (issue 25): runs the same specs with two builds of
# sweep-gpu and compares every file they write but manifest.json and report.html (which hold
# the run id, times and host) with cmp.
#
#   scripts/same-outputs.sh OLD_BINARY NEW_BINARY [WORKDIR]
#
# e.g. build the old commit in a worktree, copy its target/debug/sweep-gpu aside, build this
# one, then run this. Exits 1 if any file differs or a file set differs.
set -euo pipefail
old=$1 new=$2 work=${3:-$(mktemp -d)}
cd "$(dirname "$0")/.."
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-$(mktemp -d)}
runs=("sweeps/quick.toml cpu" "tests/fixtures/quick72.toml cpu" "sweeps/fig9_clearance.toml cpu" "tests/fixtures/quick72.toml gpu")
status=0
for r in "${runs[@]}"; do
  read -r spec backend <<<"$r"
  name=$(basename "$spec" .toml)-$backend
  for side in old new; do
    bin=${!side}
    "$bin" run "$spec" --backend "$backend" --out "$work/$side/$name" -q >/dev/null
  done
  files=$(cd "$work/old/$name" && find . -type f ! -name manifest.json ! -name report.html | sort)
  if ! diff <(cd "$work/old/$name" && find . -type f | sort) <(cd "$work/new/$name" && find . -type f | sort) >/dev/null; then
    echo "$name: the file sets differ"
    status=1
  fi
  n=0 bad=0
  while IFS= read -r f; do
    n=$((n + 1))
    cmp -s "$work/old/$name/$f" "$work/new/$name/$f" || { bad=$((bad + 1)); echo "  differs: $f"; }
  done <<<"$files"
  echo "$name: $n files compared, $bad differ"
  [ "$bad" -eq 0 ] || status=1
done
exit $status
