#!/usr/bin/env bash
# An 8-hour shift through `shearer simulate`, `estimate` and (if it exists) `report`,
# recording each step's wall time and peak resident memory (GNU time -v). The target
# (Issue 7): estimate and report in bounded memory, peak under 2 GB.
#
#   benchmarks/long_run.sh [OUT_DIR]            # default /tmp/shearer-long-run
#   SEED=2 DURATION=8h STEPS="estimate report" benchmarks/long_run.sh /tmp/lr
#
# STEPS selects steps (default: simulate estimate report); an existing OUT_DIR/shift.mcap
# is reused when simulate is left out. Run with the virtualenv active (`shearer` on
# PATH). The log takes some 4 GB of disk, the run an hour or more on two shared cores.
# Results: OUT_DIR/summary.txt (appended to), and the divergence test's view of the
# estimate (benchmarks/nis_false_alarms.py).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-/tmp/shearer-long-run}
SEED=${SEED:-1}
DURATION=${DURATION:-8h}
STEPS=${STEPS:-"simulate estimate report"}
mkdir -p "$OUT"
SUMMARY="$OUT/summary.txt"
echo "== $(date -u +%FT%TZ) $(git rev-parse --short HEAD) seed $SEED $DURATION: $STEPS" \
    >> "$SUMMARY"

measure() {  # measure NAME COMMAND...: run, keep GNU time's report, append a summary line
    local name=$1
    shift
    local rc=0
    /usr/bin/time -v -o "$OUT/$name.time" "$@" 2> "$OUT/$name.stderr" || rc=$?
    local wall rss
    wall=$(sed -n 's/.*Elapsed (wall clock) time (h:mm:ss or m:ss): //p' "$OUT/$name.time")
    rss=$(sed -n 's/.*Maximum resident set size (kbytes): //p' "$OUT/$name.time")
    printf '%-10s exit %d  wall %s  peak RSS %d MB\n' "$name" "$rc" "$wall" \
        "$((rss / 1024))" | tee -a "$SUMMARY"
}

for step in $STEPS; do
    case $step in
        simulate)
            measure simulate shearer simulate --scenario shift --duration "$DURATION" \
                --seed "$SEED" -o "$OUT/shift.mcap" --force --quiet ;;
        estimate)
            measure estimate shearer estimate "$OUT/shift.mcap" -o "$OUT/shift.estimate" \
                --force --quiet
            python benchmarks/nis_false_alarms.py "$OUT/shift.estimate.parquet" \
                | tee -a "$SUMMARY" ;;
        report)
            if shearer report --help > /dev/null 2>&1; then
                measure report shearer report "$OUT/shift.estimate.parquet" \
                    --log "$OUT/shift.mcap" --out-dir "$OUT/report" --force --quiet
            else
                echo "report     (no \`shearer report\` command yet: skipped)" | tee -a "$SUMMARY"
            fi ;;
        *) echo "unknown step $step" >&2; exit 2 ;;
    esac
done
ls -l "$OUT" >> "$SUMMARY"
