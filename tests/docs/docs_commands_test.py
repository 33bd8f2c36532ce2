#!/usr/bin/env python3
"""Every command quoted in README.md and docs/*.md exists, with the flags it names.

Commands are the lines of ```sh (and ```bash, ```shell) blocks, and inline `code` spans that
start with deploy/, build/, bench/, tests/ or .ci/. In each (split at |, &&, ||, ;), the first
word that is a path of this project is checked:
  - a built tool (build/...): it is built, or, where the build leaves it out (an optional
    dependency), its *_main.cc is in the source tree; every --flag after it is one the tool
    accepts (its --helpfull / --help when built, its ABSL_FLAGs otherwise);
  - a script (*.sh, *.py, .ci/run): it exists (and is executable where it is run, not only
    named); every --flag after it appears
    in the script, in deploy/lib.sh (which the launchers source), or in the --helpfull of a
    built service the script runs (the launchers pass flags on);
  - any other path: where a ```sh line runs it, it exists; a *.textproto after a program
    (--config FILE) exists.
Placeholders in capitals (FILE, DIR, HOST:PORT) and globs are not paths and are skipped.

  tests/docs/docs_commands_test.py REPO BUILD_DIR
"""
import glob
import os
import re
import shlex
import subprocess
import sys
import tempfile

PREFIXES = ("deploy/", "build/", "bench/", "tests/", ".ci/")
FLAG = re.compile(r"--([a-z][a-z0-9_-]*)")
SERVICES = ("actor", "learner", "replay_server", "evaluate", "health_probe",
            "import_reference", "export_reference")


def commands(path):
    """(line number, command) of every command quoted in the Markdown file at `path`."""
    out = []
    fence = None
    pending = ""
    with open(path, encoding="utf-8") as f:
        for number, line in enumerate(f, 1):
            stripped = line.strip()
            if stripped.startswith("```"):
                fence = None if fence is not None else stripped[3:].strip().lower()
                pending = ""
                continue
            if fence is not None:
                if fence in ("sh", "bash", "shell"):
                    text = pending + stripped
                    if text.endswith("\\"):
                        pending = text[:-1] + " "
                        continue
                    pending = ""
                    if text:
                        out.append((number, text, True))
                continue
            for span in re.findall(r"`([^`]+)`", line):
                if span.startswith(PREFIXES):
                    out.append((number, span, False))
    return out


def segments(command):
    """The words of each simple command in `command`, comments dropped."""
    try:
        words = shlex.split(command, comments=True)
    except ValueError:
        words = command.split()
    current = []
    for word in words:
        if word in ("|", "&&", "||", ";", "&"):
            if current:
                yield current
            current = []
        else:
            current.append(word)
    if current:
        yield current


def is_project_path(word):
    word = word[2:] if word.startswith("./") else word
    return word.startswith(PREFIXES) and not re.search(r"[*?{$<>]", word) and \
        not re.search(r"(^|/)[A-Z][A-Z_:]*(/|$)", word)


_SERVICES_BUILT = {}
_HELP_CACHE = {}  # {build: {tool: flags}}, shared by the self-check's checkers


def built_services(build):
    """{service: its path under `build`} for the services built there (found once)."""
    if build not in _SERVICES_BUILT:
        found = {}
        for root, _, names in os.walk(build):
            for name in names:
                path = os.path.join(root, name)
                if name in SERVICES and os.access(path, os.X_OK):
                    found[name] = os.path.relpath(path, build)
        _SERVICES_BUILT[build] = found
    return _SERVICES_BUILT[build]


class Checker:
    def __init__(self, repo, build):
        self.repo = repo
        self.build = build
        self.help_cache = _HELP_CACHE.setdefault(build, {})
        self.script_cache = {}
        self.problems = []
        self.checked = 0
        with open(os.path.join(repo, "deploy", "lib.sh"), encoding="utf-8") as f:
            self.lib_flags = set(FLAG.findall(f.read()))

    def tool_flags(self, path):
        """Flags the built tool at build-relative `path` accepts, or None when it is unknown."""
        if path in self.help_cache:
            return self.help_cache[path]
        binary = os.path.abspath(os.path.join(self.build, path))
        flags = None
        if os.path.isfile(binary) and os.access(binary, os.X_OK):
            flags = set()
            # --helpfull (Abseil: every flag, the shared --secrets too); --help where that
            # says nothing (Google Benchmark's and GoogleTest's binaries).
            for option in ("--helpfull", "--help"):
                # In a scratch directory: asking for help must write nothing.
                with tempfile.TemporaryDirectory() as scratch:
                    try:
                        result = subprocess.run([binary, option], capture_output=True, text=True,
                                                timeout=60, cwd=scratch)
                    except subprocess.TimeoutExpired:
                        continue
                    if os.listdir(scratch):
                        self.problems.append(f"{path} {option} writes {os.listdir(scratch)}")
                flags |= set(FLAG.findall(result.stdout + result.stderr)) - {option[2:]}
                if flags:
                    break
        else:
            name = os.path.basename(path)
            mains = [m for pattern in (name + "_main.cc", name + ".cc")
                     for m in glob.glob(os.path.join(self.repo, "**", pattern), recursive=True)]
            if mains:
                flags = set()
                for main in mains:
                    with open(main, encoding="utf-8") as f:
                        flags |= set(re.findall(r"ABSL_FLAG\([^,]+,\s*([a-z0-9_]+)", f.read()))
        self.help_cache[path] = flags
        return flags

    def script_flags(self, path, text):
        if path in self.script_cache:
            return self.script_cache[path]
        flags = set(FLAG.findall(text)) | self.lib_flags
        for service, built in built_services(self.build).items():
            if re.search(r"\b%s\b" % re.escape(service), text):
                flags |= self.tool_flags(built) or set()
        self.script_cache[path] = flags
        return flags

    def check(self, where, command, run):
        for words in segments(command):
            at = next((i for i, w in enumerate(words) if is_project_path(w)), None)
            if at is None:
                continue
            self.checked += 1
            program = words[at][2:] if words[at].startswith("./") else words[at]
            wanted = [m.group(1) for w in words[at + 1:] for m in [FLAG.match(w)] if m]
            self.check_one(where, program, wanted, run)
            for word in words[at + 1:]:
                value = word.split("=", 1)[-1]
                if value.endswith(".textproto") and is_project_path(value) and \
                        not os.path.isfile(os.path.join(self.repo, value)):
                    self.problems.append(f"{where}: {value} does not exist")

    def check_one(self, where, program, wanted, run):
        full = os.path.join(self.repo, program)
        if program.rstrip("/") == "build" or program.endswith("/"):
            return  # a directory named, not run
        if program.startswith("build/"):
            flags = self.tool_flags(program[len("build/"):])
            if flags is None:
                self.problems.append(f"{where}: {program} is neither built nor has a *_main.cc")
                return
        elif program.endswith((".sh", ".py")) or program == ".ci/run":
            if not os.path.isfile(full):
                self.problems.append(f"{where}: {program} does not exist")
                return
            if (run or wanted) and not os.access(full, os.X_OK):
                self.problems.append(f"{where}: {program} is run but not executable")
                return
            with open(full, encoding="utf-8") as f:
                flags = self.script_flags(program, f.read())
        else:
            # Another path (a config, a directory a command makes): checked only when a
            # command runs it.
            if run and not os.path.exists(full):
                self.problems.append(f"{where}: {program} does not exist")
            return
        for flag in wanted:
            if flag.replace("-", "_") not in flags and flag not in flags:
                self.problems.append(f"{where}: {program} has no flag --{flag}")


def self_check(repo, build):
    """The checker finds wrong flags, missing scripts, tools and configs, and passes right
    commands."""
    cases = [("deploy/local.sh --actors 2 --config deploy/configs/sad_2p_cpu.textproto", 0),
             ("deploy/local.sh --no_such_flag", 1), ("deploy/no_such_script.sh", 1),
             ("deploy/local.sh --config deploy/configs/no_such.textproto", 1),
             ("build/bench/replay_bench --capacity 4096", 0),
             ("build/bench/replay_bench --no_such_flag", 1), ("build/no_such_tool", 1)]
    for command, problems in cases:
        checker = Checker(repo, build)
        checker.check("self-check", command, True)
        if len(checker.problems) != problems:
            print(f"FAIL: the checker finds {checker.problems} in '{command}'")
            return False
    return True


def main():
    repo, build = sys.argv[1], sys.argv[2]
    if not self_check(repo, build):
        return 1
    checker = Checker(repo, build)
    files = [os.path.join(repo, "README.md")] + sorted(glob.glob(os.path.join(repo, "docs", "*.md")))
    for path in files:
        for number, command, run in commands(path):
            checker.check(f"{os.path.relpath(path, repo)}:{number}", command, run)
    for problem in checker.problems:
        print("FAIL:", problem)
    # A parse that finds nothing must not pass for docs that hold no wrong command.
    if checker.checked < 20:
        print(f"FAIL: only {checker.checked} commands found in {len(files)} files")
        return 1
    print(f"docs_commands_test: {checker.checked} commands in {len(files)} files, "
          f"{len(checker.problems)} problems")
    return 1 if checker.problems else 0


if __name__ == "__main__":
    sys.exit(main())
