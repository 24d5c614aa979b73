#!/usr/bin/env python3
"""The import graph's two rules (ARCHITECTURE.md, "Layers"): no module imports from a higher
layer, and no two modules import each other, directly or through others. And a third: no library
source reads the environment (`env::var`, `env::var_os`) outside `src/main.rs` and `src/cli/`.

Reads the `crate::` and `super::` paths of every non-test source file of the three crates (the
part of a file before its first `#[cfg(test)]`, comments removed; grouped `use crate::{a, b}`
expanded) and maps each to the module it names (a file, or a folder's `mod.rs`). The command
line (`src/cli/`, in the binary crate) is the top layer: it may import anything from the library,
and only its circles are looked for.

    python3 .ci/layers.py          # prints the layer graph; exits 1 on a violation
"""
import collections
import os
import re
import sys

# Lowest first. A module belongs to the first entry that is it or one of its parents.
LAYERS = {
    "src": [
        # leaves: formats and host facts, no lamina imports but each other
        ["vec3", "limits", "provenance", "io::csv", "io::vtk", "io::npy", "io::plot"],
        ["model"],
        ["solve"],
        ["integrate"],
        ["scene"],
        ["io"],
        ["run"],
        ["lib"],
        # the binary crate (src/main.rs): `crate::` there is the binary, `lamina::` the library
        ["cli"],
    ],
    "fmm/src": [["setup", "tree"], ["cache"], ["ops"], ["fftm2l"], ["engine"], ["lib"]],
    "kernels/src": [["series"], ["direct"], ["oseen", "regularized", "brinkman"], ["lib"]],
}


def module_of(root, path):
    rel = os.path.relpath(path, root)[:-3]
    parts = rel.split(os.sep)
    if parts[-1] == "mod":
        parts = parts[:-1]
    return "::".join(parts)


def resolve(root, path):
    """The longest prefix of `path` (a::b::c) that is a module file or folder under root."""
    parts = path.split("::")
    best = None
    for k in range(1, len(parts) + 1):
        p = os.path.join(root, *parts[:k])
        if os.path.exists(p + ".rs") or os.path.isdir(p):
            best = "::".join(parts[:k])
        else:
            break
    return best


def edges_of(root):
    edges = collections.defaultdict(set)
    for d, _, files in os.walk(root):
        for f in sorted(files):
            if not f.endswith(".rs"):
                continue
            path = os.path.join(d, f)
            mod = module_of(root, path)
            if root == "src" and mod in ("main", "build"):
                continue
            if f == "build.rs":
                continue
            text = open(path, encoding="utf-8").read()
            cut = text.find("#[cfg(test)]")
            if cut >= 0:
                text = text[:cut]
            text = re.sub(r"//[^\n]*", "", text)
            here = mod.split("::") if mod != "lib" else []
            parent = here[:-1] if f != "mod.rs" else here[:-1]
            sup = "::".join(parent)
            text = re.sub(r"\bsuper::", "crate::" + (sup + "::" if sup else ""), text)
            extra = []
            for g in re.finditer(r"crate::((?:[a-z_0-9]+::)*)\{([^{}]*)\}", text):
                for part in g.group(2).split(","):
                    part = part.strip().split(" ")[0]
                    if part and part != "self":
                        extra.append("crate::" + g.group(1) + part)
                    elif part == "self":
                        extra.append("crate::" + g.group(1).rstrip(":"))
            for m in re.finditer(r"crate::([a-z_0-9]+(?:::[a-z_0-9]+)*)", text + "\n" + "\n".join(extra)):
                tgt = resolve(root, m.group(1))
                if tgt is None or tgt == mod or mod.startswith(tgt + "::"):
                    continue
                edges[mod].add(tgt)
    return edges


def layer_of(layers, mod):
    best = None
    for i, names in enumerate(layers):
        for n in names:
            if mod == n or mod.startswith(n + "::"):
                if best is None or len(n) > best[1]:
                    best = (i, len(n))
    return None if best is None else best[0]


def cycles(edges):
    sys.setrecursionlimit(100000)
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    nodes = set(edges) | {w for ws in edges.values() for w in ws}
    for v in sorted(nodes):
        if v not in index:
            visit(v)
    return out


# The library reads no environment (ARCHITECTURE.md): only the binaries' entry points and the
# CLI layer may (`lamina`'s main.rs and cli/; the examples, benches and the Python module are
# outside these roots).
ENV_ALLOWED = ("src/main.rs", "src/cli/")


def env_reads():
    """(path, line number, line) of every `env::var` / `env::var_os` call in library code."""
    found = []
    for root in ("src", "kernels/src", "fmm/src"):
        for dirpath, _, files in os.walk(root):
            for f in sorted(files):
                path = os.path.join(dirpath, f)
                if not f.endswith(".rs") or path.startswith(ENV_ALLOWED):
                    continue
                with open(path, encoding="utf-8") as fh:
                    for n, line in enumerate(fh, 1):
                        code = line.split("//", 1)[0]
                        if re.search(r"\benv::var(_os)?\s*\(", code):
                            found.append((path, n, line.strip()))
    return found


def main():
    os.chdir(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    bad = 0
    for path, n, line in env_reads():
        print(f"  error: {path}:{n}: the library reads the environment (resolve it in src/main.rs or src/cli/): {line}")
        bad += 1
    for root, layers in LAYERS.items():
        edges = edges_of(root)
        print(f"{root}:")
        for i, names in enumerate(layers):
            print(f"  layer {i}: {', '.join(names)}")
        for a in sorted(edges):
            la = layer_of(layers, a)
            if la is None:
                print(f"  error: {root}: module {a} is in no layer (add it to .ci/layers.py)")
                bad += 1
                continue
            for b in sorted(edges[a]):
                lb = layer_of(layers, b)
                if lb is None:
                    print(f"  error: {root}: module {b} (imported by {a}) is in no layer")
                    bad += 1
                elif lb > la:
                    print(f"  error: {root}: {a} (layer {la}) imports {b} (layer {lb}), a higher layer")
                    bad += 1
        for c in cycles(edges):
            print(f"  error: {root}: import circle among {', '.join(c)}")
            bad += 1
    if bad:
        print(f"{bad} layer violation(s)")
        return 1
    print("layers: no upward import, no circle")
    return 0


if __name__ == "__main__":
    sys.exit(main())
