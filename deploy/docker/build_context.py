#!/usr/bin/env python3
"""Lists the files `docker build` sends from a build context, as its .dockerignore admits them.

    deploy/docker/build_context.py [CONTEXT]          # default: the repository root
    deploy/docker/build_context.py --excludes PATH [CONTEXT]

Prints one path per line, relative to CONTEXT. With --excludes it prints nothing and exits 0
when PATH (a file or directory inside CONTEXT, existing or not) would be left out of the
context, 1 when it would be sent. Exits 2 on bad usage.

The rules are those of Docker 20.10's builder (the docker.io of Debian 12), which differ from
.gitignore's: a pattern matches a path relative to the context root, so `*.key` matches only
top-level files and `**/*.key` matches at any depth; `*` and `?` never cross a `/`; `**`
crosses any number of directories, none included; a pattern also matches a path whose leading
directories it matches (`secrets` leaves out `secrets/ca.key`); the last matching pattern
decides, `!` re-admitting; a directory left out, when no `!` pattern exists, is not entered.
The Dockerfile and .dockerignore are always sent. Written here (not a library) because Debian
packages no Python binding of the builder's matcher; deploy/make_certs.sh and the tests use it.
"""

import os
import re
import sys


def compile_pattern(pattern):
    """A .dockerignore pattern as a regular expression over '/'-separated relative paths."""
    out = "^"
    i = 0
    while i < len(pattern):
        ch = pattern[i]
        if ch == "*":
            if i + 1 < len(pattern) and pattern[i + 1] == "*":
                i += 2
                if i < len(pattern) and pattern[i] == "/":
                    i += 1
                # `**` at the end matches everything; elsewhere any run of directories.
                out += ".*" if i >= len(pattern) else "(.*/)?"
                continue
            out += "[^/]*"
        elif ch == "?":
            out += "[^/]"
        elif ch == "\\" and i + 1 < len(pattern):
            i += 1
            out += re.escape(pattern[i])
        elif ch == "[":
            # A character class, as Go's filepath.Match: copied up to its closing bracket.
            end = pattern.find("]", i + 1)
            if end < 0:
                out += re.escape(ch)
            else:
                body = pattern[i + 1:end]
                if body.startswith("^"):
                    body = "^" + body[1:].replace("\\", "\\\\")
                else:
                    body = body.replace("\\", "\\\\")
                out += "[" + body + "]"
                i = end
        else:
            out += re.escape(ch)
        i += 1
    return re.compile(out + "$")


def read_patterns(context):
    """(exclusion, regex, number of path components) for each line of CONTEXT/.dockerignore."""
    patterns = []
    path = os.path.join(context, ".dockerignore")
    if not os.path.exists(path):
        return patterns
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            exclusion = line.startswith("!")
            if exclusion:
                line = line[1:].strip()
            line = os.path.normpath(line).replace(os.sep, "/")
            if len(line) > 1 and line.startswith("/"):
                line = line[1:]
            if line == ".":
                continue
            patterns.append((exclusion, compile_pattern(line), len(line.split("/"))))
    return patterns


def left_out(relpath, patterns):
    """Whether the builder leaves `relpath` out: the last matching pattern decides."""
    parent = os.path.dirname(relpath)
    parent_dirs = parent.split("/") if parent else []
    matched = False
    for exclusion, regex, dirs in patterns:
        match = bool(regex.match(relpath))
        if not match and parent_dirs and dirs <= len(parent_dirs):
            match = bool(regex.match("/".join(parent_dirs[:dirs])))
        if match:
            matched = not exclusion
    return matched


def context_files(context):
    patterns = read_patterns(context)
    has_exceptions = any(exclusion for exclusion, _, _ in patterns)
    always = {".dockerignore", "deploy/docker/Dockerfile", "Dockerfile"}
    files = []
    for root, dirs, names in os.walk(context):
        rel_root = os.path.relpath(root, context)
        rel_root = "" if rel_root == "." else rel_root.replace(os.sep, "/")
        kept_dirs = []
        for d in sorted(dirs):
            rel = f"{rel_root}/{d}" if rel_root else d
            # A left-out directory is still entered when a `!` pattern might re-admit a file.
            if has_exceptions or not left_out(rel, patterns):
                kept_dirs.append(d)
        dirs[:] = kept_dirs
        for name in sorted(names):
            rel = f"{rel_root}/{name}" if rel_root else name
            if rel in always or not left_out(rel, patterns):
                files.append(rel)
    return files


def main(argv):
    repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    args = argv[1:]
    if args and args[0] in ("-h", "--help"):
        print(__doc__.strip())
        return 0
    probe = None
    if args and args[0] == "--excludes":
        if len(args) < 2:
            print("build_context.py: --excludes needs a PATH", file=sys.stderr)
            return 2
        probe = args[1]
        args = args[2:]
    if len(args) > 1:
        print("build_context.py: at most one CONTEXT (see --help)", file=sys.stderr)
        return 2
    context = os.path.abspath(args[0] if args else repo)
    if probe is not None:
        rel = os.path.relpath(os.path.abspath(probe), context).replace(os.sep, "/")
        if rel == ".." or rel.startswith("../"):
            return 0  # outside the context: never sent
        patterns = read_patterns(context)
        # Left out itself, or under a left-out directory.
        parts = rel.split("/")
        for i in range(1, len(parts) + 1):
            if left_out("/".join(parts[:i]), patterns):
                return 0
        return 1
    for path in context_files(context):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
