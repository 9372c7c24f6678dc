#!/usr/bin/env python3
"""Installs a requirements file one package at a time, so the disk never holds more than one
downloaded wheel beside what is already installed.

`pip install -r` downloads every wheel before it unpacks any: for torch (about 3 GB of wheels
that unpack to 5 GB) that is 8 GB at the peak, and a CI machine once ran out of room there.
pip first resolves the whole file without downloading (`--dry-run --report`, from the index's
metadata), then each resolved package is installed at its resolved version with `--no-deps`:
the same set of packages as `pip install -r FILE`, in the same venv.

    python3 .ci/pip-staged.py VENV_PYTHON REQUIREMENTS
"""
import json, pathlib, subprocess, sys, tempfile

python, requirements = sys.argv[1], sys.argv[2]
pip = [python, "-m", "pip"]
with tempfile.TemporaryDirectory() as tmp:
    report = pathlib.Path(tmp) / "report.json"
    subprocess.run(pip + ["install", "--quiet", "--dry-run", "--report", str(report),
                          "-r", requirements], check=True)
    plan = json.loads(report.read_text())["install"]
for item in plan:
    meta = item["metadata"]
    pin = f"{meta['name']}=={meta['version']}"
    subprocess.run(pip + ["install", "--quiet", "--no-deps", pin], check=True)
print(f"installed {len(plan)} packages from {requirements}", file=sys.stderr)
