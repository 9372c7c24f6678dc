#!/usr/bin/env python3
"""The project's structure drawn from its imports, checked: no loop among the crates (normal,
dev and build dependencies alike), nothing in pipeline/ depends on a crate above it, and no
loop among the top-level modules of any crate (`use crate::x`, `crate::x::`, `super::x`;
comments and `mod tests` left out). Exits non-zero naming each loop.

    python3 .ci/imports.py [ROOT]
"""
import collections, json, pathlib, re, subprocess, sys
root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".").resolve()
def crate_dirs():
    for c in root.rglob("Cargo.toml"):
        if "target" in c.parts or ".venv" in c.parts or c.parent == root: continue
        if (c.parent / "src").is_dir(): yield c.parent
bad = False
for d in sorted(crate_dirs()):
    src = d / "src"
    mods = {p.stem for p in src.glob("*.rs")} | {p.name for p in src.iterdir() if p.is_dir()}
    mods -= {"lib", "main"}
    g = collections.defaultdict(set)
    for p in src.rglob("*.rs"):
        rel = p.relative_to(src).parts
        m = rel[0].removesuffix(".rs")
        if m in ("lib", "main"): continue
        text = p.read_text()
        # drop test modules
        text = re.split(r"#\[cfg\(test\)\]\s*mod tests", text)[0]
        text = re.sub(r"//[^\n]*", "", text)
        for t in re.findall(r"crate::([a-z_0-9]+)", text):
            if t in mods and t != m: g[m].add(t)
        # grouped use crate::{a, b::c}
        for grp in re.findall(r"use crate::\{([^;]*)\};", text, re.S):
            for t in re.findall(r"(?:^|[,{\s])([a-z_0-9]+)(?:::|\s*[,}]|$)", grp):
                if t in mods and t != m: g[m].add(t)
        if len(rel) == 1:
            for t in re.findall(r"super::([a-z_0-9]+)", text):
                if t in mods and t != m: g[m].add(t)
    # Tarjan SCC
    index = {}; low = {}; st = []; on = set(); sccs = []; c = [0]
    def sc(v):
        index[v] = low[v] = c[0]; c[0] += 1; st.append(v); on.add(v)
        for w in g[v]:
            if w not in index: sc(w); low[v] = min(low[v], low[w])
            elif w in on: low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = st.pop(); on.discard(w); comp.append(w)
                if w == v: break
            if len(comp) > 1: sccs.append(comp)
    for v in list(mods):
        if v not in index: sc(v)
    for comp in sccs:
        bad = True
        print(f"{d}: loop among {sorted(comp)}")
        for a in sorted(comp):
            print(f"   {a} -> {sorted(g[a] & set(comp))}")

# The crates: the workspace's dependency graph from `cargo metadata`.
meta = json.loads(subprocess.run(
    ["cargo", "metadata", "--no-deps", "--format-version", "1", "--offline"],
    cwd=root, capture_output=True, text=True, check=True).stdout)
members = {p["name"]: pathlib.Path(p["manifest_path"]).parent for p in meta["packages"]}
deps = {p["name"]: {d["name"] for d in p["dependencies"] if d["name"] in members}
        for p in meta["packages"]}
seen, path = {}, []
def visit(c):
    global bad
    seen[c] = "open"; path.append(c)
    for d in sorted(deps[c]):
        if seen.get(d) == "open":
            bad = True
            print("crate loop: " + " -> ".join(path[path.index(d):] + [d]))
        elif d not in seen:
            visit(d)
    seen[c] = "done"; path.pop()
for c in sorted(members):
    if c not in seen: visit(c)
base = {"pipeline", "schemas", "batch"}
for c, d in members.items():
    if d.relative_to(root.resolve()).parts[0] == "pipeline":
        for dep in sorted(deps[c]):
            top = members[dep].relative_to(root.resolve()).parts[0]
            if top not in base:
                bad = True
                print(f"arrow back up: {c} (pipeline/) depends on {dep} ({top}/)")
print("no loop, no arrow back up" if not bad else "")
sys.exit(1 if bad else 0)
