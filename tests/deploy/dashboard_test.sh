#!/usr/bin/env bash
# The dashboard in a real browser, and the picture of a run: starts deploy/local.sh on a small
# game (Hanabi-Very-Small, a 32-unit network, evaluations every 20 updates) with the built
# binaries, reads the dashboard's URL from its output, waits until the learner's /history holds
# evaluations, training figures and actor steps, then loads the page in headless Chromium and
# checks the DOM: every chart has drawn (data-drawn="true") from points (data-points > 0) and
# the page shows no error. Then deploy/plot.sh turns the run directory into a PNG and an SVG,
# and SIGTERM stops local.sh cleanly (SIGINT, Ctrl-C's signal, is ignored by a background job
# of a script, so the test cannot send it; local.sh traps both alike).
#
#   tests/deploy/dashboard_test.sh REPO BUILD_DIR [SCREENSHOT.png]
#
# SCREENSHOT.png, when given, keeps Chromium's screenshot of the page (docs/dashboard.png).
# Needs chromium (deploy/setup.sh installs it).
set -euo pipefail
repo=${1:?usage: dashboard_test.sh REPO BUILD_DIR [SCREENSHOT.png]}
build_dir=${2:?usage: dashboard_test.sh REPO BUILD_DIR [SCREENSHOT.png]}
screenshot=${3:-}
browser=$(command -v chromium || command -v chromium-browser || true)
[[ -n $browser ]] || { echo "FAIL: no chromium on PATH (deploy/setup.sh installs it)" >&2; exit 1; }

# shellcheck source=tests/deploy/local_run.sh
source "$(dirname "${BASH_SOURCE[0]}")/local_run.sh"
# shellcheck source=tests/deploy/poll.sh
source "$(dirname "${BASH_SOURCE[0]}")/poll.sh"

small="game.preset=Hanabi-Very-Small,model.hidden_size=32,replay.capacity=2000"
small+=",replay.min_size_to_sample=100,learner.batch_size=16,learner.eval_interval=20"
small+=",learner.eval_games=20,learner.log_interval_s=1,learner.checkpoint_interval=100"
small+=",actor.games_per_thread=16,actor.log_interval_s=2"
SKIP_SETUP=1 BUILD_DIR=$build_dir "$repo/deploy/local.sh" --run_dir "$run" --set "$small" \
  >"$tmp/local.out" 2>&1 &
local_pid=$!

url=
printed_url() {
  url=$(sed -n 's|^local.sh: dashboard \(http://127\.0\.0\.1:[0-9]*/\).*|\1|p' "$tmp/local.out")
  [[ -n $url ]] && return
  kill -0 "$local_pid" 2>/dev/null || fail "local.sh exited before printing the dashboard URL"
  return 1
}
poll_until 60 0.1 printed_url || fail "local.sh printed no dashboard URL within 60 s"
port=${url##*:}
port=${port%/}
echo "dashboard at $url"

# The history must hold what every chart draws before the browser looks.
needed=(eval/mean_score train/loss train/updates_per_s actors/steps_per_s replay/size
        replay/samples_per_insert)
history_ready() {
  local history key ready
  history=$(http_get "$port" /history || true)
  ready=1
  for key in "${needed[@]}"; do
    [[ $history == *"\"$key\":"* ]] || { ready=0; break; }
  done
  # actor steps are reported from the actor's second weights poll on; wait for a non-zero one.
  [[ $history =~ \"actors/steps_per_s\":[1-9] ]] || ready=0
  ((ready)) && return
  kill -0 "$local_pid" 2>/dev/null || fail "local.sh exited while training"
  return 1
}
poll_until 120 0.5 history_ready || fail "the learner's /history lacks some of ${needed[*]} after 120 s"

# Chromium as root needs --no-sandbox; virtual time lets the page's fetches and drawing run
# before the DOM is dumped.
chromium_flags=(--headless=new --no-sandbox --disable-gpu --disable-dev-shm-usage
                --no-first-run --user-data-dir="$tmp/profile" --virtual-time-budget=15000
                --window-size=1400,1000)
timeout 120 "$browser" "${chromium_flags[@]}" --dump-dom "$url" >"$tmp/dom.html" 2>"$tmp/chromium.err" ||
  fail "chromium --dump-dom failed: $(tail -3 "$tmp/chromium.err")"
for name in score loss updates steps replay spi; do
  element=$(grep -o "<div[^>]*id=\"chart-$name\"[^>]*>" "$tmp/dom.html" || true)
  [[ -n $element ]] || fail "the page has no chart-$name"
  [[ $element == *'data-drawn="true"'* ]] || fail "chart-$name did not draw: $element"
  points=$(sed -n 's/.*data-points="\([0-9]*\)".*/\1/p' <<<"$element")
  ((points > 0)) || fail "chart-$name holds no points: $element"
  echo "chart-$name: $points points"
done
grep -q '<canvas' "$tmp/dom.html" || fail "no canvas in the page: dygraphs drew nothing"
error=$(sed -n 's|.*<div id="error">\([^<]*\)</div>.*|\1|p' "$tmp/dom.html")
[[ -z $error ]] || fail "the page shows an error: $error"
grep -q 'score: ' "$tmp/dom.html" || fail "the summary shows no evaluation score"
if [[ -n $screenshot ]]; then
  timeout 120 "$browser" "${chromium_flags[@]}" --screenshot="$screenshot" "$url" \
    2>>"$tmp/chromium.err" || fail "chromium --screenshot failed"
  echo "screenshot in $screenshot"
fi

# The picture of the run.
"$repo/deploy/plot.sh" "$run" --out "$tmp/curves.png" || fail "deploy/plot.sh failed"
[[ $(head -c 8 "$tmp/curves.png" | od -An -tx1 | tr -d ' \n') == 89504e470d0a1a0a ]] ||
  fail "deploy/plot.sh wrote no PNG"
"$repo/deploy/plot.sh" "$run" --x updates --out "$tmp/curves.svg" || fail "plot.sh --x updates failed"
grep -q '<svg' "$tmp/curves.svg" || fail "deploy/plot.sh wrote no SVG"

# local.sh stops every service and exits 0.
kill -TERM "$local_pid"
rc=0
wait "$local_pid" || rc=$?
local_pid=
((rc == 0)) || fail "local.sh exited $rc on SIGTERM"
grep -q "local.sh: stopped" "$tmp/local.out" || fail "local.sh did not say it stopped"
echo "PASS"
