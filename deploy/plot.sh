#!/usr/bin/env bash
# Draws a run's learning curves into one PNG (or SVG) for a README or a paper: the greedy
# evaluation score with its standard error, the loss, the learner's updates per second, the
# actors' environment steps per second, the replay's size and its samples per insert. Reads
# RUN_DIR/metrics.jsonl, the learner's record of the run (a resumed run's whole history).
#
#   deploy/plot.sh RUN_DIR [--out FILE] [--x minutes|updates] [--title TEXT]
#
#   --out FILE      default: RUN_DIR/curves.png; a name ending in .svg gives an SVG
#   --x AXIS        minutes (default: wall-clock minutes since the run's first record, so a
#                   resumed run shows the time it was stopped) or updates
#   --title TEXT    default: the run directory's name
#   -h, --help      print this and exit
#
# Needs gnuplot and jq (deploy/setup.sh installs them); builds nothing.
set -euo pipefail
usage() { sed -n '2,/^[^#]/s/^# \{0,1\}//p' "${BASH_SOURCE[0]}"; }
for arg in "$@"; do
  if [[ $arg == -h || $arg == --help ]]; then usage; exit 0; fi
done

run_dir=
out=
xaxis=minutes
title=
while (($#)); do
  case $1 in
    --out) out=${2:?--out needs a file}; shift 2 ;;
    --x) xaxis=${2:?--x needs minutes or updates}; shift 2 ;;
    --title) title=${2:?--title needs a text}; shift 2 ;;
    -*) echo "plot.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    *) [[ -z $run_dir ]] || { echo "plot.sh: one RUN_DIR only (see --help)" >&2; exit 2; }
       run_dir=$1; shift ;;
  esac
done
[[ -n $run_dir ]] || { echo "plot.sh: no RUN_DIR given (see --help)" >&2; exit 2; }
metrics=$run_dir/metrics.jsonl
[[ -s $metrics ]] || { echo "plot.sh: no metrics in $metrics (is $run_dir a run directory?)" >&2; exit 2; }
[[ $xaxis == minutes || $xaxis == updates ]] || { echo "plot.sh: --x must be minutes or updates" >&2; exit 2; }
for tool in gnuplot jq; do
  command -v "$tool" >/dev/null || { echo "plot.sh: needs $tool (deploy/setup.sh installs it)" >&2; exit 1; }
done
out=${out:-$run_dir/curves.png}
title=${title:-$(basename "$(cd "$run_dir" && pwd)")}
# noenhanced: a title's underscores (a run directory's name) are not subscripts.
terminal="pngcairo noenhanced size 1500,1000 font 'DejaVu Sans,11'"
[[ $out == *.svg ]] && terminal="svg noenhanced size 1500,1000 font 'DejaVu Sans,11' background '#ffffff'"

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
# One data file per metric: "x value [sem]"; lines that are not records (a torn last line) are
# skipped, as the learner skips them.
jq -R -c '
  fromjson? | select(type == "object" and has("time") and has("step"))' "$metrics" |
  jq -s -r --arg x "$xaxis" '
    (.[0].time) as $t0 |
    .[] | . as $r | (if $x == "minutes" then (($r.time - $t0) / 60) else $r.step end) as $xv |
    ["eval/mean_score", "train/loss", "train/updates_per_s", "actors/steps_per_s",
     "replay/size", "replay/samples_per_insert"][] as $key |
    select(($r[$key] | type) == "number") |
    "\($key | gsub("/"; "_"))\t\($xv) \($r[$key]) \($r["eval/sem"] // 0)"' >"$tmp/all"
for key in eval_mean_score train_loss train_updates_per_s actors_steps_per_s replay_size \
           replay_samples_per_insert; do
  awk -F'\t' -v k="$key" '$1 == k { print $2 }' "$tmp/all" >"$tmp/$key"
done
[[ -s $tmp/eval_mean_score ]] ||
  echo "plot.sh: note: no evaluation in $metrics yet (learner.eval_interval)" >&2
xlabel=$([[ $xaxis == minutes ]] && echo "minutes" || echo "updates")

# One panel's gnuplot commands; a metric the run never wrote (an older run) gets an empty
# panel that says so, as gnuplot cannot plot an empty file.
panel() {
  local key=$1 panel_title=$2 color=$3
  echo "set title '$panel_title'"
  # Every figure but the loss is read from zero, so a flat line shows as flat.
  if [[ $key == train_loss ]]; then echo "set autoscale y"; else echo "set yrange [0:*]"; fi
  if [[ ! -s $tmp/$key ]]; then
    echo "set label 1 'not recorded in this run' at graph 0.5, 0.5 center"
    echo "plot [0:1] [0:1] 2 notitle"
    echo "unset label 1"
  elif [[ $key == eval_mean_score ]]; then
    echo "plot '$tmp/$key' using 1:(\$2-\$3):(\$2+\$3) with filledcurves lc rgb '$color', \\"
    echo "     '' using 1:2 with linespoints pt 7 ps 0.5 lc rgb '$color'"
  else
    echo "plot '$tmp/$key' using 1:2 with lines lc rgb '$color'"
  fi
}
{
  echo "set terminal $terminal"
  echo "set output '$out'"
  echo "set multiplot layout 3,2 title \"$(printf '%s' "$title" | sed 's/["\\]//g')\" font ',14'"
  echo "set grid"
  echo "set key off"
  echo "set xlabel '$xlabel'"
  echo "set style fill transparent solid 0.25 noborder"
  panel eval_mean_score 'Greedy evaluation score (band: +/- 1 s.e.)' '#1f77b4'
  panel train_loss 'Loss' '#d62728'
  panel train_updates_per_s 'Learner updates per second' '#2ca02c'
  panel actors_steps_per_s 'Actor environment steps per second' '#9467bd'
  panel replay_size 'Replay size (episodes)' '#8c564b'
  panel replay_samples_per_insert 'Replay samples per insert' '#ff7f0e'
  echo "unset multiplot"
} >"$tmp/plot.gp"
gnuplot "$tmp/plot.gp"
echo "plot.sh: wrote $out"
