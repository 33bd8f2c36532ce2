#include "learner/dashboard_page.h"

namespace hanabi::learner {
namespace {

// Kept in the binary, so a learner on any machine serves its own dashboard. Plain JavaScript
// (no build step); the metric names are those Learner writes to metrics.jsonl.
constexpr char kPage[] = R"html(<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>hanabi-sad learner</title>
<link rel="stylesheet" href="/dygraph.min.css">
<script src="/dygraph.min.js"></script>
<script src="/page_token.js"></script>
<style>
  body { font-family: sans-serif; margin: 1.5em; color: #222; }
  h1 { font-size: 1.3em; margin: 0 0 0.3em 0; }
  #summary { font-size: 0.95em; margin-bottom: 0.8em; line-height: 1.5; }
  #summary span { display: inline-block; margin-right: 1.5em; white-space: nowrap; }
  #error { color: #b00; min-height: 1.2em; }
  .grid { display: grid; grid-template-columns: repeat(auto-fill, minmax(460px, 1fr));
          gap: 1.2em; }
  .panel h2 { font-size: 1em; font-weight: normal; margin: 0 0 0.3em 0; }
  .chart { width: 100%; height: 240px; }
</style>
</head>
<body>
<h1>hanabi-sad learner</h1>
<div id="summary">waiting for /status</div>
<div>x axis: <select id="xaxis"><option value="step">updates</option>
<option value="minutes">minutes of training</option></select>
&nbsp; <a href="/status" data-endpoint>/status</a> <a href="/metrics" data-endpoint>/metrics</a>
<a href="/history" data-endpoint>/history</a> <span id="auth"></span></div>
<div id="error"></div>
<div class="grid" id="grid"></div>
<script>
"use strict";
// One chart per metric; `sem` adds a +/- 1 standard error band.
const CHARTS = [
  {name: "score", title: "Greedy evaluation score (+/- 1 s.e.)", key: "eval/mean_score",
   sem: "eval/sem"},
  {name: "loss", title: "Loss", key: "train/loss"},
  {name: "updates", title: "Learner updates per second", key: "train/updates_per_s"},
  {name: "steps", title: "Actor environment steps per second", key: "actors/steps_per_s"},
  {name: "replay", title: "Replay size (episodes)", key: "replay/size"},
  {name: "spi", title: "Replay samples per insert", key: "replay/samples_per_insert"},
];
const POLL_MS = 5000;
let records = [];  // every /history record so far
let next = 0;      // the index of the next record to ask for
const graphs = {};

function setError(text) { document.getElementById("error").textContent = text; }

for (const c of CHARTS) {
  const panel = document.createElement("div");
  panel.className = "panel";
  panel.innerHTML = '<h2></h2><div class="chart" data-points="0" data-drawn="false"></div>';
  panel.querySelector("h2").textContent = c.title;
  panel.querySelector(".chart").id = "chart-" + c.name;
  document.getElementById("grid").appendChild(panel);
}

// The rows of one chart: [x, y] or, with a standard error, [x, [y, sem]].
function rows(c, xaxis) {
  const t0 = records.length ? records[0].time : 0;
  const out = [];
  for (const r of records) {
    const y = r[c.key];
    if (typeof y !== "number") continue;  // not this record's metric, or null (NaN)
    const x = xaxis === "step" ? r.step : (r.time - t0) / 60;
    out.push(c.sem ? [x, [y, typeof r[c.sem] === "number" ? r[c.sem] : 0]] : [x, y]);
  }
  out.sort((a, b) => a[0] - b[0]);
  return out;
}

function draw() {
  const xaxis = document.getElementById("xaxis").value;
  const xlabel = xaxis === "step" ? "updates" : "minutes";
  for (const c of CHARTS) {
    const div = document.getElementById("chart-" + c.name);
    const data = rows(c, xaxis);
    div.dataset.points = data.length;
    if (data.length === 0) { div.textContent = "no points yet"; continue; }
    const options = {labels: [xlabel, c.title], errorBars: !!c.sem, sigma: 1,
                     drawPoints: data.length < 60, legend: "follow", xlabel: xlabel,
                     includeZero: c.name !== "loss", file: data};
    if (graphs[c.name] && graphs[c.name].xlabel === xlabel) {
      graphs[c.name].g.updateOptions({file: data, drawPoints: options.drawPoints});
    } else {
      if (graphs[c.name]) graphs[c.name].g.destroy();
      div.textContent = "";
      graphs[c.name] = {g: new Dygraph(div, data, options), xlabel: xlabel};
    }
    div.dataset.drawn = "true";
  }
}

function summary(s) {
  const fmt = (v, digits) => Number(v).toFixed(digits);
  const items = [
    ["updates", s.updates], ["updates/s", fmt(s.updates_per_s, 2)],
    ["loss", fmt(s.loss, 4)], ["replay", s.replay_size],
    ["samples/insert", fmt(s.replay_samples_per_insert, 2)],
    ["actor steps/s", fmt(s.actor_steps_per_s, 0)], ["actors", s.actors.length],
    ["data lag", fmt(s.data_lag_versions, 1) + " versions"],
    ["uptime", fmt(s.uptime_s / 60, 1) + " min"],
  ];
  if (s.last_evaluation) {
    const e = s.last_evaluation;
    items.unshift(["score", fmt(e.mean_score, 2) + " +/- " + fmt(e.sem, 2) + " at update " +
                   e.at_update]);
  }
  const div = document.getElementById("summary");
  div.textContent = "";
  for (const [name, value] of items) {
    const span = document.createElement("span");
    span.textContent = name + ": " + value;
    div.appendChild(span);
  }
}

// A learner started with --secrets wants a token: /page_token.js (common/http/page_token.h)
// took it from the address (https...:7280/#token=T) into PAGE_TOKEN and AUTH_HEADERS.
const AUTH = {headers: AUTH_HEADERS};
if (PAGE_TOKEN) {
  document.getElementById("auth").textContent = "(with a token, kept out of the address)";
}
// A plain link cannot send the token: with one, the links fetch their endpoint with it and
// show the answer in a new tab.
for (const link of document.querySelectorAll("a[data-endpoint]")) {
  link.addEventListener("click", async (event) => {
    if (!PAGE_TOKEN) return;
    event.preventDefault();
    const view = window.open("", "_blank");  // now, while the click allows a new tab
    const response = await fetch(link.getAttribute("href"), AUTH);
    const text = (response.ok ? "" : response.status + " ") + await response.text();
    if (!view) { setError("the browser blocked the new tab for " + link.textContent); return; }
    view.document.title = link.textContent;
    const pre = view.document.createElement("pre");
    pre.textContent = text;
    view.document.body.appendChild(pre);
  });
}

async function poll() {
  try {
    if (typeof Dygraph === "undefined") {
      throw new Error("the charting library /dygraph.min.js did not load " +
                      "(the learner's machine needs Debian's libjs-dygraphs: deploy/setup.sh)");
    }
    const history = await fetch("/history?from=" + next, AUTH);
    if (!history.ok) throw new Error("/history: " + await history.text());
    const h = await history.json();
    records = records.concat(h.records);
    next = h.next;
    const status = await fetch("/status", AUTH);
    if (!status.ok) throw new Error("/status: " + await status.text());
    summary(await status.json());
    draw();
    setError("");
  } catch (e) {
    setError(String(e.message || e));
  }
  setTimeout(poll, POLL_MS);
}

document.getElementById("xaxis").addEventListener("change", draw);
poll();
</script>
</body>
</html>
)html";

}  // namespace

absl::string_view DashboardPage() { return kPage; }

}  // namespace hanabi::learner
