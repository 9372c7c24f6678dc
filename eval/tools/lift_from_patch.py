#!/usr/bin/env python3
"""How well the observed patch alone tells whether a sealing grasp lifts its object.

A measurement tool for the question behind a lift head: the scene rows label each grasp's
lift at the object's true mass (`lift_share`, <= 1 lifts; `schemas/README.md`), which the
planner cannot see, only the patch. This fits LightGBM on the patch's 121 heights of the
fully sealing scene rows of some meshes and reports the ROC AUC of "lifts" on the rows of
the meshes left out (a quarter, drawn with `--seed`), beside the AUC of the label's own
inputs (mass and centre of mass relative to the cup, which should be about 1).

    .venv-trees/bin/python eval/tools/lift_from_patch.py shards/family-robust

Needs lightgbm, numpy, scipy and pyarrow (eval/tools/requirements-trees.txt, `make
venv-trees`); not in CI.
"""
import argparse
import glob
import os
import sys

import lightgbm as lgb
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
from scipy.stats import rankdata

COLUMNS = ["mesh", "level", "patch", "sealed_fraction", "lift_share", "object_mass_kg", "com_cup"]


def auc(y, p):
    """ROC AUC by the rank sum (Mann-Whitney), ties averaged."""
    r = rankdata(p)
    pos = y.sum()
    neg = len(y) - pos
    return (r[y].sum() - pos * (pos + 1) / 2) / (pos * neg)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", help="a dataset folder with scene rows (source = scenes or a mix)")
    ap.add_argument("--seed", type=int, default=0, help="draw of the meshes left out")
    args = ap.parse_args()
    files = sorted(glob.glob(os.path.join(args.data, "part-*.parquet")))
    if not files:
        sys.exit(f"error: no part-*.parquet shards in {args.data}")
    t = pa.concat_tables(pq.read_table(f, columns=COLUMNS) for f in files)
    # Scene rows (object rows have no level) whose every rotation seals.
    scene = pc.greater(pc.fill_null(t["level"], 0), 0)
    t = t.filter(pc.and_(scene, pc.greater_equal(t["sealed_fraction"], 1.0)))
    if t.num_rows == 0:
        sys.exit(f"{args.data}: no fully sealing scene rows")
    mesh = np.array(t["mesh"].to_pylist())
    y = np.asarray(t["lift_share"].to_numpy(zero_copy_only=False)) <= 1.0
    patch = np.asarray(t["patch"].combine_chunks().flatten().to_numpy()).reshape(t.num_rows, -1)
    heights = patch[:, 2 * patch.shape[1] // 3 :]
    com = np.asarray(t["com_cup"].combine_chunks().flatten().to_numpy()).reshape(t.num_rows, -1)
    oracle = np.c_[t["object_mass_kg"].to_numpy(zero_copy_only=False), com]
    names = np.unique(mesh)
    np.random.default_rng(args.seed).shuffle(names)
    test = np.isin(mesh, names[: len(names) // 4])
    print(f"{t.num_rows} fully sealing scene rows of {len(names)} meshes, {y.mean():.3f} lift;"
          f" {test.sum()} rows of {len(names) // 4} meshes left out ({y[test].mean():.3f} lift)")
    inputs = [("patch heights (121)", heights), ("mass and centre of mass (the label's inputs)", oracle)]
    for label, x in inputs:
        model = lgb.LGBMClassifier(n_estimators=300, learning_rate=0.05, num_leaves=63,
                                   random_state=0, verbose=-1).fit(x[~test], y[~test])
        score = auc(y[test], model.predict_proba(x[test])[:, 1])
        print(f"{label}: AUC on the meshes left out {score:.3f}")


if __name__ == "__main__":
    main()
