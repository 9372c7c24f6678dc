#!/usr/bin/env python3
"""Checks that the torch-free build (the workspace's default members: `make test-pipeline`,
`make build`) and the torch build (`make test-torch`, `make release`) turn on the same features
of every dependency they share, so cargo compiles each shared dependency once. A difference is
fixed in features/Cargo.toml. Exits non-zero naming each dependency that differs.

    python3 .ci/features.py [ROOT]
"""
import pathlib, re, subprocess, sys

root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".").resolve()
TORCH = ["-p", "suction-train", "-p", "suction-eval", "-p", "suction-cli",
         "--features", "suction-cli/torch"]

def features(args, edges):
    out = subprocess.run(
        ["cargo", "tree", "-e", edges, "-f", "{p}|{f}", "--prefix", "none", *args],
        cwd=root, capture_output=True, text=True, check=True).stdout
    found = {}
    for line in out.splitlines():
        line = line.removesuffix(" (*)")
        if "|" not in line:
            continue
        pkg, feats = line.split("|", 1)
        if "(/" in pkg or "(proc-macro)" in pkg:
            continue  # workspace crates and proc macros (built for the host either way)
        found[pkg.strip()] = feats.strip()
    return found

bad = []
# Tests and lints (dev-dependencies too), and the binaries (`make build`, `make release`).
for edges in ["normal,build,dev", "normal,build"]:
    free, torch = features([], edges), features(TORCH, edges)
    for p in sorted(free.keys() & torch.keys()):
        if free[p] != torch[p]:
            bad.append(p)
            print(f"{p} ({edges}): torch-free build [{free[p]}], torch build [{torch[p]}]")
print("one feature set for every shared dependency" if not bad else
      "these are compiled twice: turn the torch build's features on in features/Cargo.toml")
sys.exit(1 if bad else 0)
