# Sourced by side_by_side.sh and size_side_by_side.sh, after they set `work`: the
# LIGGGHTS check, an empty $work/results.txt, and `timed LABEL COMMAND...`, which runs
# the command under GNU time (its output in $work/log.LABEL) and appends
# "LABEL wall_s peak_kb" to the results.
have_liggghts=1
command -v liggghts > /dev/null || { have_liggghts=0; echo "note: liggghts not installed: its runs are skipped (apt-get install liggghts)"; }
results="$work/results.txt"
: > "$results"
timed() {
    local label="$1"; shift
    /usr/bin/time -f "%e %M" -o "$work/time.$label" "$@" > "$work/log.$label" 2>&1
    echo "$label $(cat "$work/time.$label")" >> "$results"
}
