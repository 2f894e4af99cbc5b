#!/bin/bash
# Run `acc bench` one section per call into one result file, resumably.
#
#   bash scripts/bench_by_section.sh OUT.json DOCS.md [SECTION ...]
#
# Each section runs in its own `acc bench --only SECTION` call; the calls merge into
# OUT.json (acc bench keeps the other sections of a file from the same CPU). A section
# that finished is marked in OUT.json.done/, so a run cut off (a machine restarted) goes
# on with the section it was in. At the start of a fresh run (no marks) an existing
# OUT.json is moved to OUT.json.old, so no section of an earlier run is mixed in.
# The marks are removed once every section has run.
set -u
out=${1:?usage: bench_by_section.sh OUT.json DOCS.md [SECTION ...]}
docs=${2:?usage: bench_by_section.sh OUT.json DOCS.md [SECTION ...]}
shift 2
sections=("$@")
acc=${ACC:-.venv/bin/acc}
# every section, in acc bench's own order (acc_bringup.benchmarks.SECTIONS)
[ ${#sections[@]} -gt 0 ] || read -r -a sections < <("${PY:-.venv/bin/python}" -c \
  'from acc_bringup.benchmarks import SECTIONS; print(*SECTIONS)')
[ ${#sections[@]} -gt 0 ] || { echo "no sections (is the venv set up?)" >&2; exit 2; }
marks="$out.done"
if [ ! -d "$marks" ]; then
  [ -f "$out" ] && mv "$out" "$out.old"
  mkdir -p "$marks"
fi
failed=0
for s in "${sections[@]}"; do
  if [ -f "$marks/$s" ]; then echo "== $s: done before, skipped"; continue; fi
  echo "== $s: $(date -u +%FT%TZ)"
  # acc bench's status counts every section of the merged file; this section's own
  # entry decides here
  "$acc" bench --only "$s" --out "$out" --docs "$docs"
  if python3 -c 'import json, sys
s = json.load(open(sys.argv[1]))["sections"].get(sys.argv[2])
sys.exit(0 if s is not None and "error" not in s else 1)' "$out" "$s"; then
    touch "$marks/$s"
  else
    echo "== $s: failed; rerun the script to retry it" >&2
    failed=1
  fi
done
[ "$failed" = 0 ] && rm -rf "$marks"
echo "== finished $(date -u +%FT%TZ), failed=$failed"
exit "$failed"
