#!/usr/bin/python3
"""The play page in a real browser: a person's whole games, clicked through headless Chromium.

Starts the `play` tool on a loopback port picked at run time (--port_file) and plays --games
whole games on its page (play/play_page.h) by clicking the legal-move buttons with a seeded
policy. At every render it checks that the page and GET /api/game show the person only what
they may see (no face of their own cards; every partner card's face) and that the page draws
the view the server holds. Once per run, mid-game: a stale second tab's click is refused
(409: the page shows why, nothing changes, the tab catches up); illegal and malformed POSTs get
400 with the game unchanged; a reload resumes the same game. After each game: the page names
the saved files; `play --replay` of the game record and an independent simulation of the
hanab.live JSON give the page's final score, and the hints shown during the game agree with the
deck the JSON reveals. Then #new-game deals the next game from another seed, and at the end a
game in progress is abandoned with #new-game's two clicks.

  /usr/bin/python3 tests/play/play_browser_test.py --play BUILD/play --checkpoint CKPT \
      [--games 2] [--screenshot OUT.png] [--secrets] [--keep]

--screenshot keeps a picture of a game in progress (docs); --secrets runs the tool with a
secrets directory (deploy/make_certs.sh): HTTPS and the viewer token in the page's address;
--keep keeps the temporary directory. Needs python3-selenium, chromium and chromedriver
(Debian's). Prints a line per game and PASS; exits 1 with "FAIL: ..." on any failure.
"""
import argparse
import json
import os
import random
import re
import shutil
import signal
import socket
import ssl
import subprocess
import sys
import tempfile
import time
import traceback
import urllib.error
import urllib.request

from selenium import webdriver
from selenium.common.exceptions import TimeoutException, WebDriverException
from selenium.webdriver.chrome.options import Options
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import WebDriverWait

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
START_SEED = 7


class Failure(Exception):
    pass


def check(condition, message):
    if not condition:
        raise Failure(message)


def poll_until(what, predicate, timeout_s, interval_s=0.05):
    """predicate()'s first truthy value, polled until `timeout_s` has passed."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise Failure("timed out after %.0f s waiting for %s" % (timeout_s, what))
        time.sleep(interval_s)


def free_port():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def wait_listening(what, process, port):
    def listening():
        check(process.poll() is None, "%s exited with %s" % (what, process.returncode))
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            return True
        except OSError:
            return False
    poll_until("%s to listen on 127.0.0.1:%d" % (what, port), listening, 60)


class Browser:
    """Headless Chromium and Debian's chromedriver, each a child process on a loopback port,
    and a Selenium session through them. The test starts both itself and names 127.0.0.1:
    Selenium's own Service and chromedriver's own Chromium wait for "localhost", which a machine
    without an /etc/hosts entry for it (a fresh minimal Debian chroot) never resolves."""

    def __init__(self, tmp, secrets):
        self.processes = []
        self.logs = []
        chrome_port, driver_port = free_port(), free_port()
        flags = ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                 "--window-size=1280,900", "--remote-debugging-port=%d" % chrome_port,
                 "--user-data-dir=" + os.path.join(tmp, "chromium-profile"), "--no-first-run"]
        if secrets:
            flags.append("--ignore-certificate-errors")  # make_certs.sh's CA is not Chromium's
        chrome = self.start("chromium", [CHROMIUM] + flags + ["about:blank"], tmp)
        wait_listening("chromium", chrome, chrome_port)
        driver = self.start("chromedriver", [CHROMEDRIVER, "--port=%d" % driver_port], tmp)
        wait_listening("chromedriver", driver, driver_port)
        options = Options()
        options.debugger_address = "127.0.0.1:%d" % chrome_port
        self.driver = webdriver.Remote(command_executor="http://127.0.0.1:%d" % driver_port,
                                       options=options)

    def start(self, name, command, tmp):
        log = open(os.path.join(tmp, name + ".log"), "w")
        self.logs.append(log)
        process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
        self.processes.append(process)
        return process

    def stop(self):
        for process in reversed(self.processes):
            if process.poll() is None:
                process.terminate()
                try:
                    process.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait(timeout=20)
        for log in self.logs:
            log.close()


class PlayTool:
    """The play tool under test, as a child process serving on 127.0.0.1."""

    def __init__(self, binary, checkpoint, tmp, secrets):
        self.binary, self.tmp = binary, tmp
        self.games_dir = os.path.join(tmp, "games")
        self.log_path = os.path.join(tmp, "play.log")
        port_file = os.path.join(tmp, "port")
        command = [binary, "--checkpoint", checkpoint, "--http_address", "127.0.0.1:0",
                   "--port_file", port_file, "--games_dir", self.games_dir,
                   "--seed", str(START_SEED)]
        if secrets:
            command += ["--secrets", secrets]
        self.log = open(self.log_path, "wb")
        self.port_file = port_file
        self.process = subprocess.Popen(command, cwd=tmp, stdout=self.log,
                                        stderr=subprocess.STDOUT)
        self.port = None

    def wait_for_port(self):
        """The port from --port_file ("PORT\n"), once the tool has written it."""
        def port():
            check(self.process.poll() is None,
                  "play exited (status %s) before writing its port" % self.process.returncode)
            try:
                with open(self.port_file) as f:
                    text = f.read()
            except FileNotFoundError:
                return None
            return int(text) if re.fullmatch(r"[0-9]+\n", text) else None

        self.port = poll_until("play's port file", port, 180)

    def exit_note(self):
        """How play exited, when it did before the test stopped it."""
        code = self.process.poll()
        if code is None:
            return ""
        return "play exited on its own with %s\n" % (
            "signal %d" % -code if code < 0 else "status %d" % code)

    def log_tail(self, lines=30):
        try:
            with open(self.log_path, errors="replace") as f:
                return "".join(f.readlines()[-lines:])
        except OSError:
            return ""

    def stop(self):
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=20)
        self.log.close()

    def replay(self, game_file):
        """(score, cards on the fireworks) that `play --replay` prints for a saved game record."""
        result = subprocess.run([self.binary, "--replay", game_file], capture_output=True,
                                text=True, timeout=300)
        output = result.stdout + result.stderr
        check(result.returncode == 0,
              "play --replay %s exited %d:\n%s" % (game_file, result.returncode, output[-2000:]))
        found = re.findall(r"(\d+) cards on the fireworks, score (\d+)", output)
        check(found, "play --replay %s printed no 'N cards on the fireworks, score S':\n%s" %
              (game_file, output[-2000:]))
        return int(found[-1][1]), int(found[-1][0])


class Api:
    """The tool's /api/* over urllib, as a script (not the page) sees it."""

    def __init__(self, base, token, ca_file):
        self.base, self.token = base, token
        self.context = ssl.create_default_context(cafile=ca_file) if ca_file else None

    def request(self, method, path, body=None, token=True):
        """(HTTP status, parsed JSON answer or None)."""
        request = urllib.request.Request(self.base + path, data=body, method=method)
        if body is not None:
            request.add_header("Content-Type", "application/json")
        if self.token and token:
            request.add_header("Authorization", "Bearer " + self.token)
        try:
            with urllib.request.urlopen(request, timeout=60, context=self.context) as response:
                status, text = response.status, response.read()
        except urllib.error.HTTPError as e:
            status, text = e.code, e.read()
        try:
            return status, json.loads(text)
        except ValueError:
            return status, None

    def game(self):
        status, view = self.request("GET", "/api/game")
        check(status == 200 and isinstance(view, dict),
              "GET /api/game answered %s: %s" % (status, view))
        return view


# One round trip: what the page shows, for the checks.
SNAPSHOT_JS = r"""
const text = (s) => {
  const e = document.querySelector(s);
  return e ? e.textContent.trim() : null;
};
const all = (s, root) => Array.from((root || document).querySelectorAll(s));
const hands = {};
for (const h of all('[id^="hand-"]')) {
  hands[h.id.slice(5)] = {
    text: h.innerText,
    titles: all("[title]", h).map((e) => e.title).join(" | "),
    cards: all(".card", h).map((c) => ({card: c.getAttribute("data-card"),
                                        hint_color: c.getAttribute("data-hint-color"),
                                        hint_rank: c.getAttribute("data-hint-rank")}))};
}
const fireworks = {};
for (const f of all("#fireworks .firework")) fireworks[f.dataset.color] = f.textContent;
const b = document.body.dataset;
return {rendered: b.rendered, turn: b.turn, finished: b.finished, your_turn: b.yourTurn,
        game_id: b.gameId, message: text("#message"), status: text("#status"),
        seed: text("#seed"), score: text("#score"), clues: text("#clues"),
        lives: text("#lives"), deck: text("#deck"), fireworks: fireworks, hands: hands,
        discards: all("#discards .card").length,
        moves: all("#moves .move").map((m) => ({turn: m.dataset.turn, player: m.dataset.player,
                                                 q: all(".q", m).length})),
        last_agent_q: all("#last-agent-move .q").length,
        legal: all("#legal button.move-button").map((x) => ({uid: x.dataset.uid,
                                                             kind: x.dataset.kind})),
        saved: text("#saved"), end: text("#end")};
"""


class Page:
    """One browser tab on the play page."""

    def __init__(self, driver, timeout_s):
        self.driver, self.timeout_s = driver, timeout_s

    def body(self, name):
        return self.driver.find_element(By.TAG_NAME, "body").get_attribute(name)

    def wait(self, what, predicate):
        try:
            return WebDriverWait(self.driver, self.timeout_s, poll_frequency=0.02).until(
                lambda _: predicate())
        except TimeoutException:
            message = self.driver.execute_script(
                "const e = document.getElementById('message'); return e ? e.textContent : ''")
            raise Failure("timed out after %d s waiting for %s (the page's #message: %r)" %
                          (self.timeout_s, what, message))

    def open(self, url):
        self.driver.get(url)
        self.wait("the page's first render", lambda: self.body("data-rendered") not in ("", "0",
                                                                                        None))

    def click(self, selector):
        """Clicks the element and waits for the page to draw again."""
        before = self.body("data-rendered")
        self.driver.find_element(By.CSS_SELECTOR, selector).click()
        self.wait("a render after clicking %s" % selector,
                  lambda: self.body("data-rendered") != before)

    def snapshot(self):
        return self.driver.execute_script(SNAPSHOT_JS)


def face_pattern(view):
    return re.compile("[%s][1-%d]" % ("".join(view["colors"]), view["ranks"]))


def check_render(page, api, snapshots):
    """The page against GET /api/game: they agree, and neither shows the person's own cards.
    Returns (view, snapshot) and records what a later truth check needs."""
    view = api.game()
    shown = page.snapshot()
    turn = view["turn"]
    where = "at turn %d of game %s" % (turn, view["game_id"])
    faces = face_pattern(view)
    check(shown["turn"] == str(turn), "the page shows turn %s, the server %d" %
          (shown["turn"], turn))
    check(shown["game_id"] == view["game_id"], "the page shows game %s, the server %s %s" %
          (shown["game_id"], view["game_id"], where))
    check(shown["finished"] == ("true" if view["finished"] else "false"),
          "data-finished %s %s" % (shown["finished"], where))
    check(shown["your_turn"] == ("true" if view["your_turn"] else "false"),
          "data-your-turn %s %s" % (shown["your_turn"], where))
    for key in ("seed", "score", "clues", "lives", "deck"):
        check(shown[key] == str(view[key]), "#%s shows %r, the server %r %s" %
              (key, shown[key], view[key], where))
    for i, letter in enumerate(view["colors"]):
        text = shown["fireworks"].get(letter)
        check(text is not None and str(view["fireworks"][i]) in text,
              "firework %s shows %r, the server %d %s" %
              (letter, text, view["fireworks"][i], where))
    check(shown["discards"] == len(view["discards"]), "%d discards shown, %d discarded %s" %
          (shown["discards"], len(view["discards"]), where))
    shown_moves = sorted((int(m["turn"]), int(m["player"]), m["q"]) for m in shown["moves"])
    moves = sorted((m["turn"], m["player"], len(m.get("q") or [])) for m in view["moves"])
    check(shown_moves == moves, "#moves shows %s, the server %s %s" % (shown_moves, moves, where))
    legal = sorted((int(m["uid"]), m["kind"]) for m in shown["legal"])
    check(legal == sorted((m["uid"], m["kind"]) for m in view["legal"]),
          "#legal shows %s, the server %s %s" % (legal, view["legal"], where))
    check(view["your_turn"] or not view["legal"], "legal moves when it is not your turn " + where)
    check(view["finished"] or len(view["hands"]) == view["players"], "hands missing " + where)
    record = {"turn": turn, "hands": {}}
    for hand in view["hands"]:
        p = hand["player"]
        dom = shown["hands"].get(str(p))
        check(dom is not None, "no #hand-%d %s" % (p, where))
        check(len(dom["cards"]) == len(hand["cards"]), "#hand-%d shows %d cards, the server %d %s"
              % (p, len(dom["cards"]), len(hand["cards"]), where))
        for slot, (card, shown_card) in enumerate(zip(hand["cards"], dom["cards"])):
            hint_rank = "" if card["hint_rank"] is None else str(card["hint_rank"])
            check(shown_card["hint_color"] == (card["hint_color"] or "") and
                  shown_card["hint_rank"] == hint_rank,
                  "#hand-%d card %d shows hints %s, the server %s %s" %
                  (p, slot + 1, shown_card, card, where))
            if p == view["you"]:
                check(card["card"] is None, "GET /api/game sends your own card %d: %r %s" %
                      (slot + 1, card["card"], where))
                check(shown_card["card"] == "", "your own card %d has data-card %r %s" %
                      (slot + 1, shown_card["card"], where))
            else:
                check(isinstance(card["card"], str) and faces.fullmatch(card["card"]),
                      "GET /api/game sends %r for %s's card %d %s" %
                      (card["card"], hand["name"], slot + 1, where))
                check(shown_card["card"] == card["card"], "#hand-%d card %d shows %r, not %r %s" %
                      (p, slot + 1, shown_card["card"], card["card"], where))
        if p == view["you"]:
            leak = faces.search(dom["text"]) or faces.search(dom["titles"])
            check(not leak, "your own hand's text shows a card face %r %s: %r" %
                  (leak and leak.group(0), where, dom["text"]))
        record["hands"][p] = [dict(c) for c in hand["cards"]]
    snapshots.append(record)
    return view, shown


def choose(rng, view):
    """A legal move's uid: a card surely playable, else mostly hints, then discards, then a
    risky play, so that games reach deep into the deck and some end in strikes."""
    by_kind = {}
    for m in view["legal"]:
        by_kind.setdefault(m["kind"], []).append(m["uid"])
    own = next(h for h in view["hands"] if h["player"] == view["you"])["cards"]
    plays = sorted(by_kind.get("play", []))  # every slot may be played: uid order is slot order
    if len(plays) == len(own):
        for slot, card in enumerate(own):
            options = [(c, int(r)) for c in card["colors"] for r in card["ranks"]]
            if options and all(view["fireworks"][view["colors"].index(c)] + 1 == r
                               for c, r in options):
                return plays[slot]
    roll = rng.random()
    if by_kind.get("hint") and roll < 0.55:
        return rng.choice(by_kind["hint"])
    if roll < 0.93:
        safe = by_kind.get("discard") or by_kind.get("hint")
        if safe:
            return rng.choice(safe)
    return rng.choice(view["legal"])["uid"]


def simulate_hanab_live(game, colors):
    """Plays the hanab.live JSON by its rules: (score, hands after each action as card orders
    by JSON player, ended by the rules, terminated)."""
    players = len(game["players"])
    options = game.get("options") or {}
    hand_size = ((5 if players <= 3 else 4) + (1 if options.get("oneExtraCard") else 0) -
                 (1 if options.get("oneLessCard") else 0))
    deck = game["deck"]
    for card in deck:
        check(0 <= card["suitIndex"] < len(colors) and 1 <= card["rank"] <= 5,
              "the hanab.live deck holds %s" % card)
    hands, drawn = [], 0
    for _ in range(players):
        hands.append(list(range(drawn, drawn + hand_size)))
        drawn += hand_size
    fireworks, strikes, clues, made, last_move = [0] * len(colors), 0, 8, 0, None
    states = [[list(h) for h in hands]]
    over = terminated = False
    for i, action in enumerate(game["actions"]):
        check(not over, "hanab.live action %d comes after the game ended" % i)
        kind, target, player = action["type"], action.get("target"), made % players
        if kind in (0, 1):
            check(target in hands[player], "action %d: card %s is not in player %d's hand %s" %
                  (i, target, player, hands[player]))
            hands[player].remove(target)
            card = deck[target]
            if kind == 0 and card["rank"] == fireworks[card["suitIndex"]] + 1:
                fireworks[card["suitIndex"]] += 1
                if card["rank"] == 5 and clues < 8:
                    clues += 1
            elif kind == 0:
                strikes += 1
            else:
                check(clues < 8, "action %d discards with 8 clues" % i)
                clues += 1
            if drawn < len(deck):
                hands[player].append(drawn)
                drawn += 1
                if drawn == len(deck):
                    last_move = made + 1 + players  # one more turn each, the drawer's too
        elif kind in (2, 3):
            check(clues > 0 and target != player and 0 <= target < players,
                  "action %d: a clue to %s by %d with %d clues" % (i, target, player, clues))
            clues -= 1
        elif kind == 4:
            terminated = over = True
        else:
            raise Failure("hanab.live action %d has type %s" % (i, kind))
        made += 1
        over = over or strikes >= 3 or sum(fireworks) == 5 * len(colors) or made == last_move
        states.append([list(h) for h in hands])
    return ((0 if strikes >= 3 else sum(fireworks)), sum(fireworks), states,
            over and not terminated, terminated)


def check_truth(view, game, snapshots, colors):
    """The hanab.live JSON's score and cards on the fireworks, and its deck against every hand
    the game showed."""
    score, played, states, by_rules, terminated = simulate_hanab_live(game, colors)
    players = len(game["players"])
    check(players == view["players"], "hanab.live names %d players" % players)
    # JSON player j is seat (start + j) % players; the names tell the start.
    start = view["names"].index(game["players"][0]) if game["players"][0] in view["names"] else 0
    moves = len(game["actions"]) - (1 if terminated else 0)
    check(moves == view["turn"], "the hanab.live JSON has %d moves, the game %d" %
          (moves, view["turn"]))
    check(by_rules or terminated, "the hanab.live game does not end by the rules")
    for record in snapshots:
        check(record["turn"] < len(states), "the page showed turn %d; hanab.live has %d moves" %
              (record["turn"], len(states) - 1))
        hands = states[record["turn"]]
        for seat, cards in record["hands"].items():
            truth = [game["deck"][o] for o in hands[(seat - start) % players]]
            check(len(truth) == len(cards), "turn %d: seat %d holds %d cards in hanab.live, %d "
                  "on the page" % (record["turn"], seat, len(truth), len(cards)))
            for slot, (card, real) in enumerate(zip(cards, truth)):
                letter, rank = colors[real["suitIndex"]], real["rank"]
                where = "turn %d, seat %d card %d (%s%d)" % (record["turn"], seat, slot + 1,
                                                             letter, rank)
                if card["card"] is not None:
                    check(card["card"] == "%s%d" % (letter, rank), "%s shown as %s" %
                          (where, card["card"]))
                check(card["hint_color"] in (None, letter), "%s hinted %s" %
                      (where, card["hint_color"]))
                check(card["hint_rank"] in (None, rank),
                      "%s hinted %s" % (where, card["hint_rank"]))
                check(letter in card["colors"] and str(rank) in card["ranks"],
                      "%s shown as possibly only %s / %s" % (where, card["colors"], card["ranks"]))
    return score, played


def saved_path(path, tmp):
    return path if os.path.isabs(path) else os.path.join(tmp, path)


def finish_game(page, api, tool, view, snapshots, tmp):
    """After a game: the page's account of it against the saved files. Returns a summary."""
    shown = page.snapshot()
    check(shown["legal"] == [], "legal moves shown after the game ended")
    check(view["end"], "a finished game without 'end' text")
    check(view["lives"] > 0 or view["score"] == 0,
          "a game lost to strikes shows the score %d, not 0" % view["score"])
    check(view["end"] in shown["end"] and str(view["score"]) in shown["end"],
          "#end shows %r, not the score %d and %r" % (shown["end"], view["score"], view["end"]))
    saved = view.get("saved")
    check(isinstance(saved, dict), "a finished game with saved = %r" % saved)
    # A game hanab.live has no variant for (fewer than 3 colours) is saved without that form.
    kinds = ("hanab_live", "game", "episode") if saved.get("hanab_live") else ("game", "episode")
    for key in kinds:
        check(saved.get(key) and saved[key] in shown["saved"], "#saved shows %r, not the %s file"
              " %r" % (shown["saved"], key, saved.get(key)))
        check(os.path.isfile(saved_path(saved[key], tmp)), "no saved %s file %s" %
              (key, saved[key]))
    with open(saved_path(saved["game"], tmp)) as f:
        record = json.load(f)
    check(record.get("seed") == view["seed"] and record.get("score") == view["score"] and
          len(record.get("moves", [])) == view["turn"],
          "the game record says seed %s, score %s, %d moves; the page %d, %d, %d" %
          (record.get("seed"), record.get("score"), len(record.get("moves", [])), view["seed"],
           view["score"], view["turn"]))
    # The score alone would compare 0 with 0 for every game lost to strikes: the cards on the
    # fireworks are compared too.
    on_fireworks = sum(view["fireworks"])
    replayed, replayed_fireworks = tool.replay(saved_path(saved["game"], tmp))
    check((replayed, replayed_fireworks) == (view["score"], on_fireworks),
          "play --replay gives score %d with %d cards on the fireworks, the page %d and %d" %
          (replayed, replayed_fireworks, view["score"], on_fireworks))
    simulated = "none (no hanab.live variant)"
    if saved.get("hanab_live"):
        with open(saved_path(saved["hanab_live"], tmp)) as f:
            hanab = json.load(f)
        simulated, simulated_fireworks = check_truth(view, hanab, snapshots, view["colors"])
        check((simulated, simulated_fireworks) == (view["score"], on_fireworks),
              "the hanab.live JSON gives score %d with %d cards on the fireworks, the page %d "
              "and %d" % (simulated, simulated_fireworks, view["score"], on_fireworks))
    mine = sum(1 for m in view["moves"] if m["player"] == view["you"])
    return ("seed %d: %d moves (%d yours), score %d/%d (%s), %d cards on the fireworks; "
            "replay %d, hanab.live %s" %
            (view["seed"], view["turn"], mine, view["score"], view["max_score"], view["end"],
             on_fireworks, replayed, simulated))


def stale_tab_and_bad_requests(page, api, url, snapshots):
    """A second tab's stale click is refused and changes nothing; so are illegal and malformed
    POSTs; a reload resumes the game."""
    driver = page.driver
    first = driver.current_window_handle
    driver.switch_to.new_window("tab")
    second = driver.current_window_handle
    page.open(url)
    view, _ = check_render(page, api, snapshots)
    driver.switch_to.window(first)
    page.click('#legal button.move-button[data-uid="%d"]' % view["legal"][0]["uid"])
    moved, _ = check_render(page, api, snapshots)
    check(moved["turn"] > view["turn"], "a move left the game at turn %d" % moved["turn"])
    driver.switch_to.window(second)
    stale = page.snapshot()
    check(stale["turn"] == str(view["turn"]), "the second tab redrew by itself")
    page.click('#legal button.move-button[data-uid="%s"]' % stale["legal"][-1]["uid"])
    after, shown = check_render(page, api, snapshots)
    check(shown["message"], "the stale tab's refused click shows no #message")
    check(after["turn"] == moved["turn"] and after["moves"] == moved["moves"],
          "the stale click changed the game: turn %d, not %d" % (after["turn"], moved["turn"]))
    refusal = shown["message"]
    driver.close()
    driver.switch_to.window(first)
    if moved["finished"]:
        return None  # the rest needs a game in progress: the next game tries again
    turn = moved["turn"]
    legal = {m["uid"] for m in moved["legal"]}
    not_legal = next(u for u in range(10000) if u not in legal)
    bodies = (b'{"turn": %d, "uid": 9999}' % turn, b'{"turn": %d, "uid": %d}' % (turn, not_legal),
              b'{"turn": %d, "uid": ' % turn, b"[1, 2]", b'{"turn": %d}' % turn, b"")
    for body in bodies:
        status, answer = api.request("POST", "/api/move", body)
        check(status == 400 and isinstance(answer, dict) and answer.get("error"),
              "POST /api/move %r answered %s %s, not 400 with an error" % (body, status, answer))
        check(api.game() == moved, "POST /api/move %r (refused) changed the game" % body)
    status, answer = api.request("POST", "/api/new", b"{not json")
    check(status == 400, "POST /api/new with a malformed body answered %s %s" % (status, answer))
    check(api.game() == moved, "a refused POST /api/new changed the game")
    # A reload shows the same game: turn, partners' faces, hints.
    before = page.snapshot()
    page.driver.refresh()
    page.wait("the reloaded page's render", lambda: page.body("data-rendered") not in ("", "0"))
    _, reloaded = check_render(page, api, snapshots)
    check(reloaded["turn"] == before["turn"] and reloaded["hands"] == before["hands"],
          "the reload shows turn %s, not %s, or other hands" % (reloaded["turn"], before["turn"]))
    check(reloaded["message"] == "", "the reloaded page shows a message")
    return refusal


def abandon(page, api, games_dir):
    """#new-game mid-game: the first click only arms it, the second deals a new game; the
    abandoned one (it had a move) is saved."""
    view = api.game()
    if view["finished"] or not view["legal"]:
        page.click("#new-game")
        view = api.game()
    if view["turn"] == 0 or not view["your_turn"]:
        page.click('#legal button.move-button[data-uid="%d"]' % view["legal"][0]["uid"])
        view = api.game()
    if view["finished"]:
        return "skipped (the game ended on its first move)"
    page.driver.find_element(By.ID, "new-game").click()
    page.wait("#new-game armed", lambda: page.driver.find_element(By.ID, "new-game")
              .get_attribute("data-armed") == "true")
    check(api.game()["game_id"] == view["game_id"], "one click on #new-game mid-game dealt")
    page.click("#new-game")
    dealt = api.game()
    check(dealt["game_id"] != view["game_id"] and dealt["seed"] != view["seed"],
          "two clicks on #new-game did not deal a new game")
    check(any(name.startswith(view["game_id"]) for name in os.listdir(games_dir)),
          "the abandoned game %s was not saved in %s" % (view["game_id"], games_dir))
    return "abandoned %s at turn %d" % (view["game_id"], view["turn"])


def run(args, tmp):
    secrets = token = None
    if args.secrets:
        secrets = os.path.join(tmp, "secrets")
        subprocess.run([os.path.join(REPO, "deploy", "make_certs.sh"), secrets], check=True,
                       stdout=subprocess.DEVNULL, timeout=120)
        with open(os.path.join(secrets, "viewer.token")) as f:
            token = f.read().strip()
    tool = PlayTool(os.path.abspath(args.play), os.path.abspath(args.checkpoint), tmp, secrets)
    driver = browser = None
    try:
        tool.wait_for_port()
        scheme = "https" if secrets else "http"
        base = "%s://127.0.0.1:%d" % (scheme, tool.port)
        api = Api(base, token, os.path.join(secrets, "ca.pem") if secrets else None)
        url = base + "/" + ("#token=" + token if token else "")
        if token:
            status, _ = api.request("GET", "/api/game", token=False)
            check(status == 401, "GET /api/game without the token answered %d, not 401" % status)
            with open(os.path.join(secrets, "actor.token")) as f:
                actor = Api(base, f.read().strip(), os.path.join(secrets, "ca.pem"))
            status, _ = actor.request("GET", "/api/game")
            # play accepts the viewer token alone: any other is not one it knows.
            check(status == 401, "GET /api/game with the actor's token answered %d, not 401" %
                  status)
        browser = Browser(tmp, secrets)
        driver = browser.driver
        page = Page(driver, args.timeout)
        page.open(url)
        if token:
            check("token" not in driver.current_url, "the token stays in the address: %s" %
                  driver.current_url)
        rng = random.Random(args.policy_seed)
        seeds, refusal, screenshot_taken = [], None, not args.screenshot
        for number in range(1, args.games + 1):
            snapshots = []
            view, shown = check_render(page, api, snapshots)
            check(view["turn"] < view["players"], "game %d starts at turn %d" %
                  (number, view["turn"]))
            if number == 1:
                check(view["seed"] == START_SEED, "the first game has seed %s, not --seed %d" %
                      (view["seed"], START_SEED))
            check(view["seed"] not in seeds, "game %d deals seed %s again" % (number, view["seed"]))
            seeds.append(view["seed"])
            my_moves = 0
            while not view["finished"]:
                check(view["your_turn"] and view["legal"], "turn %d: not finished, not your "
                      "turn, no legal moves" % view["turn"])
                if refusal is None and my_moves == 3:
                    refusal = stale_tab_and_bad_requests(page, api, url, snapshots)
                    view, shown = check_render(page, api, snapshots)
                    continue
                page.click('#legal button.move-button[data-uid="%d"]' % choose(rng, view))
                my_moves += 1
                view, shown = check_render(page, api, snapshots)
                check(shown["message"] == "", "a legal move shows the message %r" %
                      shown["message"])
                if not screenshot_taken and my_moves >= 4 and shown["last_agent_q"] > 0:
                    driver.execute_script("window.scrollTo(0, 0)")
                    check(driver.save_screenshot(os.path.abspath(args.screenshot)),
                          "cannot write the screenshot %s" % args.screenshot)
                    screenshot_taken = True
            print("game %d, %s" % (number, finish_game(page, api, tool, view, snapshots, tmp)))
            sys.stdout.flush()
            if number < args.games:
                page.click("#new-game")
        check(refusal is not None, "no game lasted long enough for the stale-tab check")
        print("stale tab refused: %s" % refusal)
        print("new game mid-game: %s" % abandon(page, api, tool.games_dir))
        check(screenshot_taken, "no game in progress showed an agent's Q values to screenshot")
        if args.screenshot:
            print("screenshot in %s" % args.screenshot)
    except Exception:
        print(tool.exit_note() + "play's log (last lines):\n" + tool.log_tail(), file=sys.stderr)
        raise
    finally:
        if driver is not None:
            driver.quit()
        if browser is not None:
            browser.stop()
        tool.stop()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--play", required=True, help="the play binary")
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--games", type=int, default=2)
    parser.add_argument("--screenshot", help="write a PNG of a game in progress here")
    parser.add_argument("--secrets", action="store_true",
                        help="serve HTTPS with a token (deploy/make_certs.sh)")
    parser.add_argument("--policy_seed", type=int, default=1, help="the clicking policy's seed")
    parser.add_argument("--timeout", type=int, default=60, help="seconds to wait for a render")
    parser.add_argument("--keep", action="store_true", help="keep the temporary directory")
    args = parser.parse_args()
    tmp = tempfile.mkdtemp(prefix="play_browser_test.")
    try:
        run(args, tmp)
    except (Failure, WebDriverException, subprocess.SubprocessError, OSError) as e:
        if not isinstance(e, Failure):
            traceback.print_exc()
        print("FAIL: %s" % (e.msg if isinstance(e, WebDriverException) else e), file=sys.stderr)
        sys.exit(1)
    finally:
        if args.keep:
            print("kept %s" % tmp)
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    print("PASS")


if __name__ == "__main__":
    main()
