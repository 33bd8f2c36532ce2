#include "play/play_page.h"

namespace hanabi::play {
namespace {

// Kept in the binary, so the play tool on any machine serves its own page; plain JavaScript
// (no build step) on the game view of play/play_server.h. Everything is drawn from each view
// the server answers, so a reload or a second tab shows the same game.
constexpr char kPage[] = R"html(<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>Hanabi with the agent</title>
<script src="/page_token.js"></script>
<style>
  * { box-sizing: border-box; }
  body { margin: 0; font-family: system-ui, "Segoe UI", "DejaVu Sans", Arial, sans-serif;
         font-size: 15px; color: #1f2933; background: #eceae4; }
  header { display: flex; align-items: center; gap: 1.2em; padding: 0.55em 1.2em;
           background: #22303c; color: #f5f5f5; }
  header .title { font-size: 1.25em; font-weight: 600; white-space: nowrap; }
  header .title span { font-weight: normal; color: #b8c4ce; }
  #status { flex: 1; font-size: 1.1em; }
  #status.yours { color: #ffd75e; font-weight: 600; }
  .newgame { display: flex; gap: 0.4em; align-items: center; }
  #new-seed { width: 8.5em; padding: 0.35em 0.5em; border-radius: 5px; border: 1px solid #63717d;
              background: #2e3e4b; color: #f5f5f5; font-size: 0.95em; }
  button { font: inherit; cursor: pointer; border-radius: 6px; }
  button:disabled { cursor: default; opacity: 0.55; }
  #new-game { padding: 0.35em 0.9em; border: 1px solid #8795a1; background: #34495a;
              color: #fff; }
  #new-game.primary { background: #e8a317; border-color: #e8a317; color: #1f2933;
                      font-weight: 600; }
  #new-game[data-armed="true"] { background: #c0392b; border-color: #c0392b; }
  #stats { display: flex; gap: 2.2em; align-items: baseline; padding: 0.5em 1.2em;
           background: #fbfaf7; border-bottom: 1px solid #d8d4ca; }
  .stat .label { color: #66737f; margin-right: 0.35em; font-size: 0.9em; text-transform: uppercase;
                 letter-spacing: 0.04em; }
  .stat .value { font-size: 1.45em; font-weight: 600; }
  .stat .of { color: #66737f; }
  .tokens { margin-left: 0.4em; letter-spacing: 0.08em; }
  .token { display: inline-block; width: 0.8em; height: 0.8em; border-radius: 50%;
           margin-right: 0.12em; vertical-align: -0.05em; }
  .token.clue { background: #2f6fd6; }
  .token.life { background: #d64535; }
  .token.spent { background: #d2cec5; }
  #message { margin: 0.6em 1.2em 0 1.2em; padding: 0.5em 0.8em; border-radius: 6px;
             background: #fde3df; color: #8b1a10; border: 1px solid #f0a59b; }
  #message:empty { display: none; }
  main { display: grid; grid-template-columns: minmax(0, 1fr) 430px; gap: 0.7em;
         padding: 0.6em 1.2em 1em 1.2em; }
  .column { display: flex; flex-direction: column; gap: 0.6em; min-width: 0; }
  .panel { background: #fff; border-radius: 8px; padding: 0.45em 0.8em 0.55em 0.8em;
           box-shadow: 0 1px 3px rgba(0, 0, 0, 0.12); }
  .panel h2 { font-size: 0.82em; text-transform: uppercase; letter-spacing: 0.05em;
              color: #66737f; margin: 0 0 0.4em 0; font-weight: 600; }
  .table { display: flex; gap: 2em; }
  .table .discard-side { flex: 1; min-width: 0; }
  .panel h2 .sub { text-transform: none; letter-spacing: 0; font-weight: normal; }
  .hand.to-move { box-shadow: 0 0 0 3px #e8a317; }
  /* Two or more partners: their hands side by side, on smaller cards. */
  #hands.many { flex-direction: row; flex-wrap: wrap; }
  #hands.many .hand { flex: 1 1 330px; }
  #hands.many .hand.own-hand { flex-basis: 100%; }
  #hands.many .partner .slot { width: 62px; }
  #hands.many .partner .card { width: 52px; height: 70px; }
  #hands.many .partner .card .rank { font-size: 34px; }
  #hands.many .partner .knows { font-size: 9.5px; }
  #hands.many .partner .pip { min-width: 9.5px; padding: 0; }
  /* Cards: the colour as the background, the rank large. */
  .row { display: flex; gap: 0.45em; flex-wrap: wrap; align-items: flex-start; }
  .slot { width: 72px; text-align: center; }
  .card { position: relative; width: 60px; height: 80px; margin: 0 auto; border-radius: 8px;
          border: 2px solid rgba(0, 0, 0, 0.25); display: flex; align-items: center;
          justify-content: center; box-shadow: 0 1px 2px rgba(0, 0, 0, 0.2); }
  .card .rank { font-size: 42px; font-weight: 700; line-height: 1; }
  .card .corner { position: absolute; top: 3px; left: 6px; font-size: 13px; font-weight: 700; }
  .card .slot-number { position: absolute; top: 3px; right: 6px; font-size: 11px; opacity: 0.75; }
  .card .label { position: absolute; bottom: 3px; left: 0; right: 0; font-size: 10.5px; }
  .c-R { background: #d9412f; color: #fff; }
  .c-Y { background: #f2c21b; color: #3b2e00; }
  .c-G { background: #2f9e4f; color: #fff; }
  .c-W { background: #f7f7f4; color: #333; border-color: #9a9a9a; }
  .c-B { background: #2f6fd6; color: #fff; }
  .c-X { background: #8a7fa8; color: #fff; }
  .card.unknown { background: repeating-linear-gradient(45deg, #dcd8ce, #dcd8ce 6px,
                  #e6e2d9 6px, #e6e2d9 12px); color: #55606a; border-style: dashed; }
  .card.own:not(.unknown) { border-style: dashed; border-color: rgba(0, 0, 0, 0.45); }
  .card.mini { width: 28px; height: 38px; border-radius: 5px; border-width: 1px; margin: 0; }
  .card.mini .rank { font-size: 18px; }
  #discards { gap: 0.3em; }
  .card.firework { width: 54px; height: 72px; }
  .card.firework .rank { font-size: 32px; }
  .card.firework.empty { opacity: 0.35; }
  .knows { margin-top: 4px; font-size: 11px; line-height: 1.35; white-space: nowrap; }
  .pip { display: inline-block; min-width: 11.5px; padding: 0 1px; border-radius: 3px;
         font-weight: 700; }
  .pip.out { opacity: 0.18; }
  .pip.hinted { outline: 2px solid #1f2933; outline-offset: -1px; }
  .pip.rank-pip { color: #1f2933; }

  /* The person's moves. */
  #legal { display: grid; grid-template-columns: minmax(125px, 0.7fr) minmax(125px, 0.7fr) 3fr;
           gap: 0.8em; }
  #legal:empty { display: none; }
  .group h3 { font-size: 0.8em; margin: 0 0 0.35em 0; color: #66737f; font-weight: 600;
              text-transform: uppercase; }
  .group .buttons { display: flex; flex-direction: column; gap: 0.3em; }
  .group[data-kind="hint"] .buttons {
    display: grid; grid-template-columns: repeat(auto-fill, minmax(200px, 1fr)); }
  .move-button { padding: 0.28em 0.5em; border: 1px solid #b9c2ca; background: #f6f8fa;
                 text-align: left; font-size: 0.9em; }
  .move-button:hover:enabled { background: #e4ecf4; }
  .group[data-kind="play"] .move-button { border-left: 5px solid #2f9e4f; }
  .group[data-kind="discard"] .move-button { border-left: 5px solid #d9412f; }
  .group[data-kind="hint"] .move-button { border-left: 5px solid #2f6fd6; }
  #waiting { color: #66737f; }
  #waiting:empty { display: none; }
  #end { font-size: 1.15em; }
  #end:empty, #saved:empty { display: none; }
  #end .final { font-size: 1.5em; font-weight: 700; margin-right: 0.3em; }
  #saved { margin-top: 0.5em; font-size: 0.9em; }
  #saved div { margin: 0.15em 0; }
  code { font-family: "DejaVu Sans Mono", Consolas, monospace; font-size: 0.92em;
         background: #f1efe9; padding: 0 0.25em; border-radius: 3px; overflow-wrap: anywhere; }
  /* Moves and the agents' Q values. */
  #last-agent-move .text { font-size: 1.08em; font-weight: 600; margin-bottom: 0.35em; }
  #last-agent-move .none { color: #66737f; }
  #last-agent-move .qs { font-size: 1em; }
  .explain { color: #66737f; font-size: 0.82em; margin-top: 0.35em; }
  .moves-panel { flex: 1; min-height: 0; display: flex; flex-direction: column; }
  #moves { list-style: none; margin: 0; padding: 0; overflow-y: auto; max-height: 360px;
           flex: 1; }
  .move { padding: 0.35em 0.2em; border-bottom: 1px solid #eeebe4; }
  .move .turn { display: inline-block; min-width: 2.2em; color: #8a949d; font-size: 0.85em; }
  .move.mine .text { color: #0d4f8b; }
  .move.latest { background: #fff7df; }
  .qs { list-style: none; margin: 0.2em 0 0 2.2em; padding: 0; font-size: 0.85em; }
  .q { display: flex; align-items: center; gap: 0.45em; margin: 0.12em 0; }
  .q .q-val { width: 3.6em; text-align: right; font-variant-numeric: tabular-nums;
              color: #34495a; }
  .q .bar { width: 70px; height: 8px; background: #eceae4; border-radius: 4px; flex: none; }
  .q .bar i { display: block; height: 100%; background: #8aa4bd; border-radius: 4px; }
  .q.best .bar i { background: #e8a317; }
  .q.best .q-text { font-weight: 600; }
  #seed-note { font-size: 0.9em; line-height: 1.5; }
  #seed { font-weight: 700; }
</style>
</head>
<body data-rendered="0" data-turn="" data-finished="false" data-your-turn="false"
      data-game-id="">
<header>
  <div class="title">Hanabi <span>with the agent</span></div>
  <div id="status">loading the game</div>
  <div class="newgame">
    <input id="new-seed" inputmode="numeric" placeholder="seed (optional)"
           title="Deal this seed; empty: the next one">
    <button id="new-game" data-armed="false">New game</button>
  </div>
</header>
<div id="stats">
  <div class="stat"><span class="label">Score</span><span class="value" id="score">0</span>
    <span class="of">/ <span id="max-score">25</span></span></div>
  <div class="stat"><span class="label">Clues</span><span class="value" id="clues">0</span>
    <span class="of">/ <span id="max-clues">8</span></span><span class="tokens" id="clue-tokens">
    </span></div>
  <div class="stat"><span class="label">Lives</span><span class="value" id="lives">0</span>
    <span class="of">/ <span id="max-lives">3</span></span><span class="tokens" id="life-tokens">
    </span></div>
  <div class="stat"><span class="label">Deck</span><span class="value" id="deck">0</span>
    <span class="of">cards</span></div>
  <div class="stat"><span class="label">Turn</span><span class="value" id="turn">0</span></div>
</div>
<div id="message" role="alert"></div>
<main>
  <div class="column">
    <section class="panel table">
      <div><h2>Fireworks</h2><div class="row" id="fireworks"></div></div>
      <div class="discard-side"><h2>Discards</h2><div class="row" id="discards"></div></div>
    </section>
    <div class="column" id="hands"></div>
    <section class="panel" id="moves-panel">
      <h2 id="legal-title">Your moves</h2>
      <div id="waiting"></div>
      <div id="legal"></div>
      <div id="end"></div>
      <div id="saved"></div>
    </section>
  </div>
  <div class="column">
    <section class="panel"><h2>The agent's latest move</h2><div id="last-agent-move">
      <div class="none">none yet</div></div></section>
    <section class="panel moves-panel"><h2>Moves <span class="sub">(newest first)</span></h2>
      <ol id="moves"></ol></section>
    <section class="panel" id="seed-note">Seed <span id="seed"></span>. The same deal can be
      replayed: <code id="seed-play"></code> deals it again, and
      <code id="seed-evaluate"></code> has the agents play it alone.</section>
  </div>
</main>
<script>
"use strict";
// A server started with --secrets wants a token: /page_token.js (common/http/page_token.h) took
// it from the address (/#token=T) into PAGE_TOKEN and AUTH_HEADERS.
const KNOWN_COLORS = "RYGWB";  // the card colours the style sheet has; others draw as c-X
const ARM_MS = 5000;

let view = null;     // the game view drawn last
let busy = false;    // a request is in flight: clicks wait for its answer
let rendered = 0;
let armTimer = null;

function byId(id) { return document.getElementById(id); }
function setMessage(text) { byId("message").textContent = text; }

// An element with a class and children (strings become text: nothing from the server is ever
// parsed as HTML).
function el(tag, className, children) {
  const node = document.createElement(tag);
  if (className) node.className = className;
  for (const child of children || []) {
    node.appendChild(typeof child === "string" ? document.createTextNode(child) : child);
  }
  return node;
}

function colorClass(letter) { return "c-" + (KNOWN_COLORS.includes(letter) ? letter : "X"); }

// The server's answer: {ok: true, data} or {ok: false, status, error}.
async function call(method, path, body) {
  const init = {method: method, headers: Object.assign({}, AUTH_HEADERS), cache: "no-store"};
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = body;
  }
  let response;
  let text;
  try {
    response = await fetch(path, init);
    text = await response.text();
  } catch (e) {
    return {ok: false, status: 0, error: "cannot reach the play server (" + e.message + ")"};
  }
  let data = null;
  try { data = JSON.parse(text); } catch (e) { data = null; }
  if (response.ok && data) return {ok: true, data: data};
  let error = data && data.error ? String(data.error) : (text || response.statusText);
  if (response.status === 401) {
    error += " (open the address the play tool printed, the one ending in #token=...)";
  }
  return {ok: false, status: response.status, error: error};
}

async function load() {
  const answer = await call("GET", "/api/game");
  if (answer.ok) {
    render(answer.data);
  } else {
    const before = byId("message").textContent;
    setMessage((before ? before + " " : "") + "Loading the game failed: " + answer.error);
  }
}

// POSTs `body` (JSON text) to `path` and draws the answer; after a refusal, shows it and draws
// the game as it is now.
async function act(path, body) {
  if (busy) return;
  busy = true;
  setBusy(true);
  setMessage("");
  try {
    const answer = await call("POST", path, body);
    if (answer.ok) {
      render(answer.data);
    } else {
      setMessage(answer.error);
      await load();
    }
  } finally {
    busy = false;
    setBusy(false);
  }
}

function setBusy(on) {
  document.body.dataset.busy = on ? "true" : "false";
  for (const button of document.querySelectorAll("button.move-button, #new-game")) {
    button.disabled = on;
  }
}

// The colours and ranks a card may still be, as pips; the hinted ones ringed.
function knowledge(v, c) {
  const colors = el("div", "knows-colors");
  v.colors.forEach((letter, i) => {
    if (i > 0) colors.appendChild(document.createTextNode(" "));
    const pip = el("span", "pip " + colorClass(letter), [letter]);
    if (!String(c.colors || "").includes(letter)) pip.classList.add("out");
    if (c.hint_color === letter) pip.classList.add("hinted");
    pip.title = v.color_names[i] + (pip.classList.contains("out") ? ": ruled out" : "");
    colors.appendChild(pip);
  });
  const ranks = el("div", "knows-ranks");
  for (let r = 1; r <= v.ranks; ++r) {
    if (r > 1) ranks.appendChild(document.createTextNode(" "));
    const pip = el("span", "pip rank-pip", [String(r)]);
    if (!String(c.ranks || "").includes(String(r))) pip.classList.add("out");
    if (c.hint_rank === r) pip.classList.add("hinted");
    ranks.appendChild(pip);
  }
  return el("div", "knows", [colors, ranks]);
}

// One card of a hand: the face for a partner's; for the person's own, "?" or what hints told.
function handCard(v, c, own, slot) {
  const face = c.card || "";
  const hintColor = c.hint_color || "";
  const hintRank = c.hint_rank === null || c.hint_rank === undefined ? "" : String(c.hint_rank);
  const shownColor = face ? face[0] : hintColor;
  const card = el("div", "card " + (shownColor ? colorClass(shownColor) : "unknown") +
                  (own ? " own" : ""));
  card.dataset.card = face;
  card.dataset.hintColor = hintColor;
  card.dataset.hintRank = hintRank;
  card.appendChild(el("div", "slot-number", [String(slot + 1)]));  // "card N" of the moves
  if (face) {
    card.appendChild(el("div", "corner", [face[0]]));
    card.appendChild(el("div", "rank", [face.slice(1)]));
  } else {
    card.appendChild(el("div", "rank", [hintRank || "?"]));
    if (hintColor) {
      card.appendChild(el("div", "label", [v.color_names[v.colors.indexOf(hintColor)] || "?"]));
    }
  }
  const hinted = [];
  if (hintColor) hinted.push(v.color_names[v.colors.indexOf(hintColor)] || hintColor);
  if (hintRank) hinted.push(hintRank);
  card.title = (own ? "You know: " : "They know: ") +
      (hinted.length ? "hinted " + hinted.join(", ") : "no hints") +
      "; could be " + (c.colors || "") + " / " + (c.ranks || "");
  return el("div", "slot", [card, knowledge(v, c)]);
}

function renderHands(v) {
  const hands = byId("hands");
  hands.textContent = "";
  hands.classList.toggle("many", v.players > 2);
  // Partners first, in turn order after the person, then the person's hand by their moves.
  const order = [];
  for (let i = 1; i <= v.players; ++i) order.push((v.you + i) % v.players);
  for (const p of order) {
    const hand = v.hands.find((h) => h.player === p);
    if (!hand) continue;
    const own = p === v.you;
    const title = el("h2", "", [own ? "Your hand " : (hand.name || v.names[p]) + "'s hand ",
        el("span", "sub", [own ? "(what you know: hinted colour and rank, what it could be)"
                               : "(and what they know)"])]);
    const row = el("div", "row");
    row.id = "hand-" + p;
    hand.cards.forEach((c, slot) => row.appendChild(handCard(v, c, own, slot)));
    const panel = el("section", "panel hand " + (own ? "own-hand" : "partner"), [title, row]);
    if (!v.finished && v.current_player === p) panel.classList.add("to-move");
    hands.appendChild(panel);
  }
}

function tokens(id, kind, have, max) {
  const box = byId(id);
  box.textContent = "";
  for (let i = 0; i < max; ++i) box.appendChild(el("span", "token " + (i < have ? kind : "spent")));
}

function renderTable(v) {
  const fireworks = byId("fireworks");
  fireworks.textContent = "";
  v.colors.forEach((letter, i) => {
    const n = v.fireworks[i] || 0;
    const card = el("div", "card firework " + colorClass(letter) + (n ? "" : " empty"),
                    [el("div", "rank", [String(n)]), el("div", "label", [v.color_names[i]])]);
    card.dataset.color = letter;
    card.title = v.color_names[i] + ": " + n + " of " + v.ranks + " played";
    fireworks.appendChild(card);
  });
  const discards = byId("discards");
  discards.textContent = "";
  // Sorted by colour, then rank, so what is gone reads at a glance.
  const sorted = v.discards.slice().sort((a, b) => (v.colors.indexOf(a[0]) -
      v.colors.indexOf(b[0])) || (Number(a.slice(1)) - Number(b.slice(1))));
  for (const face of sorted) {
    const card = el("div", "card mini " + colorClass(face[0]),
                    [el("div", "rank", [face.slice(1)])]);
    card.dataset.card = face;
    card.title = face;
    discards.appendChild(card);
  }
  if (!sorted.length) discards.appendChild(el("span", "explain", ["none yet"]));
}

// The Q values of an agent's move, the highest first, as bars.
function qList(q) {
  const list = el("ol", "qs");
  const values = q.map((x) => Number(x.q));
  const top = Math.max(0, ...values.filter((x) => isFinite(x)));
  q.forEach((x, i) => {
    const value = values[i];
    const bar = el("i");
    bar.style.width = (top > 0 && value > 0 ? Math.round(100 * value / top) : 0) + "%";
    const item = el("li", "q" + (i === 0 ? " best" : ""), [
        el("span", "q-val", [isFinite(value) ? value.toFixed(2) : String(x.q)]),
        el("span", "bar", [bar]), el("span", "q-text", [String(x.text)])]);
    item.dataset.q = String(x.q);
    list.appendChild(item);
  });
  return list;
}

function isAgentMove(v, m) { return m.player !== v.you; }

function renderMoves(v) {
  const moves = byId("moves");
  moves.textContent = "";
  for (let i = v.moves.length - 1; i >= 0; --i) {
    const m = v.moves[i];
    const item = el("li", "move" + (isAgentMove(v, m) ? " agent" : " mine") +
                    (i === v.moves.length - 1 ? " latest" : ""),
                    [el("span", "turn", [String(m.turn)]), el("span", "text", [String(m.text)])]);
    item.dataset.turn = String(m.turn);
    item.dataset.player = String(m.player);
    if (m.q && m.q.length) item.appendChild(qList(m.q));
    moves.appendChild(item);
  }
  if (!v.moves.length) moves.appendChild(el("li", "explain", ["no moves yet"]));
  const last = byId("last-agent-move");
  last.textContent = "";
  const agent = v.moves.slice().reverse().find((m) => isAgentMove(v, m));
  if (!agent) {
    last.appendChild(el("div", "none", ["none yet"]));
    return;
  }
  last.dataset.turn = String(agent.turn);
  last.appendChild(el("div", "text", [String(agent.text)]));
  if (agent.q && agent.q.length) {
    last.appendChild(qList(agent.q));
    last.appendChild(el("div", "explain", [
        "Its top three legal moves by Q value: the points it expects still to score after " +
        "each. The move it made is the first."]));
  }
}

function renderLegal(v) {
  const legal = byId("legal");
  legal.textContent = "";
  const groups = [["play", "Play"], ["discard", "Discard"], ["hint", "Hint"]];
  for (const [kind, title] of groups) {
    const moves = v.legal.filter((m) => m.kind === kind);
    if (!moves.length && !v.legal.length) continue;
    const buttons = el("div", "buttons");
    for (const m of moves) {
      const button = el("button", "move-button", [String(m.text)]);
      button.dataset.uid = String(m.uid);
      button.dataset.kind = m.kind;
      button.addEventListener("click", () =>
          act("/api/move", JSON.stringify({turn: v.turn, uid: m.uid})));
      buttons.appendChild(button);
    }
    if (!moves.length) {
      buttons.appendChild(el("span", "explain", [kind === "discard" ? "not with all clues"
                                                                      : "none"]));
    }
    const group = el("div", "group", [el("h3", "", [title]), buttons]);
    group.dataset.kind = kind;
    legal.appendChild(group);
  }
  byId("legal-title").textContent = v.finished ? "Game over" : "Your moves";
  byId("waiting").textContent = v.finished || v.your_turn ? "" :
      (v.names[v.current_player] || "The agent") + " is to move.";
  const end = byId("end");
  const saved = byId("saved");
  end.textContent = "";
  saved.textContent = "";
  if (!v.finished) return;
  end.appendChild(el("span", "final", ["Final score " + v.score + " / " + v.max_score]));
  end.appendChild(el("span", "", [v.end ? String(v.end) : ""]));
  if (v.saved) {
    const rows = [["hanab.live replay (its replay viewer loads it: Watch Specific Replay, JSON)",
                   v.saved.hanab_live], ["game record (play --replay FILE)", v.saved.game],
                  ["episode", v.saved.episode]];
    saved.appendChild(el("div", "", ["Saved:"]));
    for (const [what, path] of rows) {
      if (path) saved.appendChild(el("div", "", [what + ": ", el("code", "", [String(path)])]));
    }
  } else {
    saved.appendChild(el("div", "explain", ["This game was not saved."]));
  }
}

function render(v) {
  view = v;
  disarm();
  const status = byId("status");
  status.className = "";
  if (v.finished) {
    status.textContent = "Game over: score " + v.score + " / " + v.max_score +
                         (v.end ? ". " + v.end : "");
  } else if (v.your_turn) {
    status.textContent = "Your turn";
    status.className = "yours";
  } else {
    status.textContent = (v.names[v.current_player] || "The agent") + " to move";
  }
  byId("seed").textContent = String(v.seed);
  byId("seed-play").textContent = "play --seed " + v.seed;
  byId("seed-evaluate").textContent = "evaluate --seed " + v.seed + " --games 1";
  byId("score").textContent = String(v.score);
  byId("max-score").textContent = String(v.max_score);
  byId("clues").textContent = String(v.clues);
  byId("max-clues").textContent = String(v.max_clues);
  byId("lives").textContent = String(v.lives);
  byId("max-lives").textContent = String(v.max_lives);
  byId("deck").textContent = String(v.deck);
  byId("turn").textContent = String(v.turn);
  tokens("clue-tokens", "clue", v.clues, v.max_clues);
  tokens("life-tokens", "life", v.lives, v.max_lives);
  renderTable(v);
  renderHands(v);
  renderLegal(v);
  renderMoves(v);
  byId("new-game").classList.toggle("primary", !!v.finished);
  const body = document.body.dataset;
  body.turn = String(v.turn);
  body.finished = v.finished ? "true" : "false";
  body.yourTurn = v.your_turn ? "true" : "false";
  body.gameId = String(v.game_id);
  rendered += 1;
  body.rendered = String(rendered);  // last: a test that sees it sees all of the above
}

// New game: one click once the game is over (or before its first move); mid-game the first
// click arms the button and a second within ARM_MS abandons the game (a modal confirm() would
// block the page, and scripts driving it).
function disarm() {
  const button = byId("new-game");
  clearTimeout(armTimer);
  button.dataset.armed = "false";
  button.textContent = "New game";
}

byId("new-game").addEventListener("click", () => {
  const button = byId("new-game");
  const seed = byId("new-seed").value.trim();
  if (seed !== "" && !/^[0-9]{1,19}$/.test(seed)) {
    setMessage("A seed is a whole number, such as 7 (or leave it empty for the next deal).");
    return;
  }
  if (view && !view.finished && view.turn > 0 && button.dataset.armed !== "true") {
    button.dataset.armed = "true";
    button.textContent = "Click again to abandon this game";
    armTimer = setTimeout(disarm, ARM_MS);
    return;
  }
  disarm();
  byId("new-seed").value = "";
  // The seed's digits go as they are, so seeds past 2^53 keep every digit.
  act("/api/new", seed === "" ? "{}" : '{"seed": ' + seed + "}");
});

load();
</script>
</body>
</html>
)html";

}  // namespace

absl::string_view PlayPage() { return kPage; }

}  // namespace hanabi::play
