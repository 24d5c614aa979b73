#!/usr/bin/env python3
"""Functions longer than a limit (default 150 lines) outside tests, in the three crates and the
Python binding: the rule of ARCHITECTURE.md ("Layers").

A function runs from its `fn` line to the brace that closes its body; braces inside strings,
character literals and comments are skipped. A `#[cfg(test)]` module and the files under
`tests/`, `benches/` and `examples/` are not read.

    python3 .ci/long_functions.py [--limit N] [--check]

With `--check` it exits 1 when a function is over the limit and not listed in ALLOWED below
(functions waiting for their split, each with the issue that splits it); an ALLOWED entry
that is no longer over the limit is an error too, so the list only shrinks.
"""
import os
import re
import sys

ROOTS = ["src", "fmm/src", "kernels/src", "python/src"]
ALLOWED = set()

FN = re.compile(r"^\s*(?:pub(?:\([^)]*\))?\s+)?(?:const\s+)?(?:async\s+)?(?:unsafe\s+)?(?:extern\s+\"[^\"]*\"\s+)?fn\s+([A-Za-z_0-9]+)")
IMPL = re.compile(r"^\s*impl(?:<[^>]*>)?\s+(?:[A-Za-z_0-9:<>, ]+\s+for\s+)?([A-Za-z_0-9]+)")


def strip(line, state):
    """The line without strings, chars and comments; state carries block comments and strings."""
    out = []
    i = 0
    n = len(line)
    while i < n:
        if state["block"]:
            j = line.find("*/", i)
            if j < 0:
                return "".join(out)
            state["block"] = False
            i = j + 2
            continue
        if state["str"]:
            if line[i] == "\\":
                i += 2
                continue
            if line[i] == '"':
                state["str"] = False
            i += 1
            continue
        c = line[i]
        if line.startswith("//", i):
            break
        if line.startswith("/*", i):
            state["block"] = True
            i += 2
            continue
        m = re.match(r'r(#*)"', line[i:])
        if m and (i == 0 or not (line[i - 1].isalnum() or line[i - 1] == "_")):
            end = '"' + m.group(1)
            j = line.find(end, i + len(m.group(0)))
            i = n if j < 0 else j + len(end)
            continue
        if c == '"':
            state["str"] = True
            i += 1
            continue
        if c == "'":
            m = re.match(r"'(\\.|[^\\'])'", line[i:]) or re.match(r"'\\u\{[0-9a-fA-F]+\}'", line[i:])
            if m:
                i += len(m.group(0))
                continue
        out.append(c)
        i += 1
    return "".join(out)


def functions(path):
    lines = open(path, encoding="utf-8").read().split("\n")
    state = {"block": False, "str": False}
    found = []
    stack = []  # (name, start line, depth at open)
    depth = 0
    impl_name = None
    impl_depth = None
    pending = None
    paren = 0
    for k, raw in enumerate(lines):
        if raw.strip().startswith("#[cfg(test)]"):
            break
        line = strip(raw, state)
        m = FN.match(line)
        if m and pending is None:
            pending = (m.group(1), k)
        mi = IMPL.match(line)
        if mi and impl_name is None:
            impl_name, impl_depth = mi.group(1), depth
        for c in line:
            if c == "{":
                if pending is not None:
                    name = pending[0] if impl_name is None else f"{impl_name}::{pending[0]}"
                    stack.append((name, pending[1], depth))
                    pending = None
                depth += 1
            elif c == "}":
                depth -= 1
                if stack and stack[-1][2] == depth:
                    name, start, _ = stack.pop()
                    found.append((name, start + 1, k - start + 1))
                if impl_name is not None and depth == impl_depth:
                    impl_name = None
            elif c in "([":
                paren += 1
            elif c in ")]":
                paren -= 1
            elif c == ";" and pending is not None and paren == 0:
                pending = None  # a declaration without a body (a trait method)
    return found


def main():
    os.chdir(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    limit = 150
    args = sys.argv[1:]
    if "--limit" in args:
        limit = int(args[args.index("--limit") + 1])
    rows = []
    for root in ROOTS:
        for d, _, files in os.walk(root):
            for f in sorted(files):
                if f.endswith(".rs"):
                    p = os.path.join(d, f)
                    for name, line, n in functions(p):
                        if n > limit:
                            rows.append((n, f"{p}:{line}", name))
    rows.sort(reverse=True)
    bad = 0
    seen = set()
    for n, where, name in rows:
        key = f"{where.split(':')[0]}::{name}"
        seen.add(key)
        mark = "" if key in ALLOWED else "  (not allowed)"
        if key not in ALLOWED:
            bad += 1
        print(f"{n:5d}  {where}  {name}{mark if '--check' in args else ''}")
    stale = sorted(ALLOWED - seen)
    for s in stale:
        print(f"allowed but no longer over {limit} lines: {s} (remove it from ALLOWED)")
    print(f"{len(rows)} function(s) over {limit} lines")
    if "--check" in args and (bad or stale):
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
