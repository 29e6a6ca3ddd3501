#!/usr/bin/env bash
# N = 10⁶ disks at P = 0.41 (r_out ≈ 610): preparation by one enthalpy minimisation, then
# one inflation–deflation cycle at ε = 5 %, FIRE with dt_max from the contacts' stiffness
# (the fastest measured path, `cargo xtask cycle --fast`). Measures what issue 8 asks:
# wall time and peak resident memory of each stage.
#
#   cargo build --release -p amorph-cli && scripts/million.sh [DIR]
#
# Writes into DIR (default target/million):
#   run/            the cycle's run directory (results.json, timing.json, configs, profiles);
#                   rerunning the script resumes it from its last snapshot (every 5 min,
#                   inside the preparation and the cycle's relaxations alike)
#   time-v.txt      /usr/bin/time -v of the last process (peak memory, CPU time); a resumed
#                   run appends the previous process's to time-v-all.txt first
#   rss.csv         resident memory sampled every 2 s: unix time, VmRSS in kB, stage
#   stages.txt      per stage: wall time (timing.json) and peak sampled VmRSS
#   log.txt         the cycle's progress
# The preparation's FIRE restarts by regions of PREP_RESTART_REGION disks (default 1024:
# 0.53-0.71 of the default's force evaluations at N = 80,000 over 4 seeds,
# docs/performance.md, session 29) and takes N_delay PREP_N_DELAY (default: FIRE's 20;
# 5 took a median 0.79 alone, and did not help with the regional restarts). Empty values
# leave FIRE's defaults, as the run of 2026-12-25 was started: it resumes with
# PREP_RESTART_REGION= (a resume needs the parameters it started with).
# Threads: RAYON_NUM_THREADS (default: all cores). N=… and EPS=… change the size and ε. Takes hours
# on 2 cores (the initial relaxation alone took 75 min, 2026-12-25); AMORPH=… picks the binary.
set -euo pipefail
cd "$(dirname "$0")/.."
DIR=${1:-target/million}
BIN=${AMORPH:-target/release/amorph}
EPS=${EPS:-0.05}
[ -x "$BIN" ] || { echo "million.sh: $BIN not found; build it with: cargo build --release -p amorph-cli" >&2; exit 2; }
[ -x /usr/bin/time ] || { echo "million.sh: /usr/bin/time not found; install it with: apt-get install time" >&2; exit 2; }
mkdir -p "$DIR"
# a resume would overwrite the last process's record: keep every one
if [ -s "$DIR/time-v.txt" ]; then
    { echo "== process that ended $(date -r "$DIR/time-v.txt" -u +%FT%TZ)"; cat "$DIR/time-v.txt"; } >>"$DIR/time-v-all.txt"
fi
resume=()
[ -d "$DIR/run" ] && resume=(--resume)
nd=()
PREP_N_DELAY=${PREP_N_DELAY-}
PREP_RESTART_REGION=${PREP_RESTART_REGION-1024}
[ -n "$PREP_N_DELAY" ] && nd+=(--prep-n-delay "$PREP_N_DELAY")
[ -n "$PREP_RESTART_REGION" ] && nd+=(--prep-restart-region "$PREP_RESTART_REGION")
/usr/bin/time -v -o "$DIR/time-v.txt" "$BIN" cycle --n "${N:-1000000}" --pressure 0.41 \
    --inflation "$EPS" --adaptive-dt-max "${nd[@]}" --out "$DIR/run" "${resume[@]}" 2>>"$DIR/log.txt" &
tpid=$!
sleep 1
pid=$(pgrep -P "$tpid" | head -n 1 || true)
# the sampler: the stage is the last "stage X ..." line of the log
[ -f "$DIR/rss.csv" ] || echo "unix_time,vmrss_kb,stage" >"$DIR/rss.csv"
while [ -n "$pid" ] && [ -r "/proc/$pid/status" ]; do
    rss=$(awk '/^VmRSS:/ {print $2}' "/proc/$pid/status" 2>/dev/null || true)
    stage=$(grep -o '^stage [^ ]*' "$DIR/log.txt" | tail -n 1 | cut -d' ' -f2 | sed 's/^prepare$/prepared/' || true)
    [ -n "$rss" ] && echo "$(date +%s),$rss,${stage:-start}" >>"$DIR/rss.csv"
    sleep 2
done
rc=0
wait "$tpid" || rc=$?
{
    echo "stage wall_s peak_vmrss_MB"
    for st in $(tail -n +2 "$DIR/rss.csv" | cut -d, -f3 | awk '!seen[$0]++'); do
        secs=$(grep -o "\"$st\": [0-9.e+-]*" "$DIR/run/timing.json" 2>/dev/null | awk '{print $2}' || true)
        peak=$(awk -F, -v s="$st" '$3 == s && $2 > m {m = $2} END {printf "%.0f", m / 1024}' "$DIR/rss.csv")
        echo "$st ${secs:-running} $peak"
    done
    echo "peak sampled VmRSS over every process: $(awk -F, 'NR > 1 && $2 > m {m = $2} END {if (m) printf "%.0f MB", m / 1024; else printf "none sampled (a run under 2 s)"}' "$DIR/rss.csv")"
    echo "the last process (time-v-all.txt has the earlier ones):"
    grep -E "Maximum resident|Elapsed|User time|System time" "$DIR/time-v.txt"
} | tee "$DIR/stages.txt"
exit "$rc"
