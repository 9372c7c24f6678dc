#!/usr/bin/env python3
"""The tree baseline: gradient-boosted trees on hand features of the observed patch.

A measurement tool, not a pipeline stage: it trains LightGBM on a dataset's training split and
scores other datasets with the metrics of `suction-train evaluate` (same rows, same groups of
2,000 consecutive rows, the same tie rules), so its numbers sit beside the CNN's and the
baselines' in train/README.md. Two models:

- `plain`: one L2 regressor on the quality (the issue's measurement);
- `seal-quality`: the CNN's decomposition, a cross-entropy classifier on `sealed_fraction`
  and an L2 regressor on `ln(1 + q_s)` over the rows that seal (weighted by the share),
  combined as `(1 - p) F_N + p q_s`. Its sure pick is reported too.

With `--cnn DIR` (one `suction-train evaluate --predictions` CSV per test set, named after
the set's folder), the CNN is re-scored from its CSV beside them and so is `ensemble`: the
mean of the CNN's and the seal-quality trees' `ln(1 + q)` (and of their seal probabilities,
for the sure pick).

Features, from the patch alone (what a planner has): the cup radius estimated from the x, y
channels (as `suction_train::input::estimate_radius_mm`), the 121 heights in cup radii
clipped to +-3 r (as the CNN's input), and 23 summaries of the heights inside the cup (plane
and quadratic fits, their residuals, the ring's residual range, extremes, misses).

    make venv-trees
    .venv-trees/bin/python eval/tools/tree_baseline.py --train shards/ycb --rows 100000 \\
        --test shards/ycb-seed13 shards/ycb-seed14 --out reports/trees.json

Needs lightgbm, numpy, scipy and pyarrow (eval/tools/requirements-trees.txt); not in CI.
"""
import argparse
import glob
import json
import os
import sys
import time

import numpy as np
import pyarrow.parquet as pq

F_N = 35.0
GRID = 11
PATCH_LEN = 3 * GRID * GRID
SURE_TOLERANCE_N = 0.2  # suction_plan::config::SURE_PICK_TOLERANCE_N

_gx, _gy = np.meshgrid(np.arange(GRID) - 5.0, np.arange(GRID) - 5.0)  # [row][col]
_gx, _gy = _gx.ravel() / 5.0, _gy.ravel() / 5.0
_rad = np.hypot(_gx, _gy)
_inside = _rad <= 1.0 + 1e-9
_ring = (_rad[_inside] > 0.75)
_a1 = np.stack([_gx[_inside], _gy[_inside], np.ones(_inside.sum())], 1)
_a2 = np.stack([_gx[_inside] ** 2, _gy[_inside] ** 2, _gx[_inside] * _gy[_inside],
                _gx[_inside], _gy[_inside], np.ones(_inside.sum())], 1)
_p1, _p2 = np.linalg.pinv(_a1), np.linalg.pinv(_a2)


def features(patch):
    """`patch`: (n, 363) raw patches ([channel][row][col], mm). Returns (n, 144) float32."""
    x, y, z = patch[:, :121], patch[:, 121:242], patch[:, 242:]
    gx, gy = _gx * 5, _gy * 5
    r = np.maximum(((x * gx).sum(1) + (y * gy).sum(1)) / (gx ** 2 + gy ** 2).sum() * 5.0, 1e-3)
    zr = np.clip(z / r[:, None], -3, 3)
    zi = zr[:, _inside]
    c1 = zi @ _p1.T
    res1 = zi - c1 @ _a1.T
    c2 = zi @ _p2.T
    res2 = zi - c2 @ _a2.T
    tilt = np.arctan(np.hypot(c1[:, 0], c1[:, 1]))
    miss = (zi < -1.0).sum(1)
    ring = res1[:, _ring]
    return np.column_stack([
        r, c1, np.hypot(c1[:, 0], c1[:, 1]), tilt, np.sqrt((res1 ** 2).mean(1)), res1.max(1),
        res1.min(1), c2, np.sqrt((res2 ** 2).mean(1)), np.abs(res2).max(1), zi.min(1), zi.max(1),
        zi.std(1), ring.max(1) - ring.min(1), miss,
        np.where(miss > 0, F_N, 2 * F_N * np.sin(tilt / 2)), zr,
    ]).astype(np.float32)


def load(folder, split=None, limit=0, stride=1):
    """Features, quality and sealed fraction of a dataset folder's rows in file order."""
    files = sorted(glob.glob(os.path.join(folder, 'part-*.parquet')))
    if not files:
        sys.exit(f'error: no part-*.parquet shards in {folder}')
    xs, qs, ss, n = [], [], [], 0
    for path in files:
        t = pq.read_table(path, columns=['split', 'patch', 'quality', 'sealed_fraction'])
        patch = t.column('patch').combine_chunks().flatten().to_numpy().reshape(-1, PATCH_LEN)
        keep = np.ones(len(t), bool)
        if split is not None:
            keep = t.column('split').to_numpy(zero_copy_only=False) == split
        idx = np.nonzero(keep)[0][::stride]
        xs.append(features(patch[idx]))
        qs.append(t.column('quality').to_numpy()[idx])
        ss.append(t.column('sealed_fraction').to_numpy()[idx])
        n += len(idx)
        if limit and n >= limit:
            break
    cut = slice(0, limit or None)
    return np.concatenate(xs)[cut], np.concatenate(qs)[cut], np.concatenate(ss)[cut]


def load_cnn(path, quality):
    """The columns of a `suction-train evaluate --predictions` CSV, checked against the set."""
    if not os.path.exists(path):
        sys.exit(f'error: no CNN predictions at {path} (suction-train evaluate --rows all --examples 0 --predictions {path})')
    with open(path) as f:
        names = f.readline().strip().split(',')
    table = np.genfromtxt(path, delimiter=',', skip_header=1, ndmin=2)  # empty cells: nan
    cols = {n: table[:, i] for i, n in enumerate(names)}
    if len(table) != len(quality) or np.abs(cols['quality'] - quality).max() > 1e-3:
        sys.exit(f'error: {path} does not hold the rows of its set in order ({len(table)} rows against '
                 f'{len(quality)}); score it with --rows all --examples 0')
    out = {'prediction': cols['prediction'].astype(np.float32)}
    if 'seal_probability' in cols and np.isfinite(cols['seal_probability']).all():
        out['seal_probability'] = cols['seal_probability'].astype(np.float32)
    return out


def metrics(pred, q, s, seal=None, group=2000):
    """`suction-train evaluate`'s metrics over consecutive groups of `group` rows."""
    from scipy.stats import spearmanr
    pred, q = pred.astype(np.float32), q.astype(np.float32)
    sealed, full, rel = q < F_N - 1e-4, s >= 1.0, q >= 1.0
    out = {
        'spearman': float(spearmanr(pred, q)[0]),
        'spearman_sealed': float(spearmanr(pred[sealed], q[sealed])[0]),
        'spearman_fully_sealed': float(spearmanr(pred[full], q[full])[0]),
        'rel_error': float(np.mean(np.abs((pred[rel] - q[rel]) / q[rel]))),
        'rmse': float(np.sqrt(np.mean((pred - q) ** 2))),
    }
    hits, regret, sure = 0, [], []
    ar = np.arange(group)
    groups = len(q) // group
    for g in range(groups):
        sl = slice(g * group, (g + 1) * group)
        qq, pp = q[sl], pred[sl]
        truth = np.lexsort((ar, qq))
        order = np.lexsort((ar, pp))
        hits += int((qq[order[:10]] <= qq[truth[9]]).sum())
        regret.append(float(qq[order[0]] - qq[truth[0]]))
        if seal is not None:
            c = np.nonzero(pp <= pp[order[0]] + np.float32(SURE_TOLERANCE_N))[0]
            pick = c[np.lexsort((c, pp[c], -seal[sl][c]))[0]]
            sure.append(float(qq[pick] - qq[truth[0]]))
    out.update(groups=groups, top10_precision=hits / (10 * groups), regret_at_1=float(np.mean(regret)),
               regret_at_1_p90=float(np.quantile(regret, 0.9)), catastrophic=int(sum(r > 5 for r in regret)))
    if seal is not None:
        out.update(sure_pick=float(np.mean(sure)), sure_pick_catastrophic=int(sum(r > 5 for r in sure)))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--train', required=True, help='dataset folder; its training split is used')
    ap.add_argument('--rows', type=int, default=100_000, help='training rows (every 2nd row of the split, in file order)')
    ap.add_argument('--test', nargs='+', required=True, help='dataset folders scored on all their rows')
    ap.add_argument('--rounds', type=int, default=150, help='boosting rounds per model (early stopping on 2 %% of the rows)')
    ap.add_argument('--threads', type=int, default=2)
    ap.add_argument('--out', help='JSON file for the results')
    ap.add_argument('--cnn', help='folder of `suction-train evaluate --predictions` CSVs, <set name>.csv: '
                    'adds the CNN and the CNN + trees ensemble')
    ap.add_argument('--predictions', help='folder for one CSV per test set (row, quality, sealed_fraction, '
                    'plain, prediction, seal_probability), rows in the order of `suction-train evaluate --predictions`')
    args = ap.parse_args()
    import lightgbm as lgb

    t0 = time.time()
    x, q, s = load(args.train, split='train', limit=args.rows, stride=2)
    val = np.random.default_rng(0).random(len(q)) < 0.02
    tr = ~val
    params = dict(num_leaves=255, learning_rate=0.05, min_data_in_leaf=50, feature_fraction=0.8,
                  bagging_fraction=0.8, bagging_freq=1, num_threads=args.threads, verbose=-1, seed=0)
    stop = [lgb.early_stopping(50, verbose=False)]

    def fit(objective, rows, target, weight=None):
        d = lgb.Dataset(x[rows & tr], target[rows & tr], weight=None if weight is None else weight[rows & tr])
        v = lgb.Dataset(x[rows & val], target[rows & val], reference=d,
                        weight=None if weight is None else weight[rows & val])
        return lgb.train(dict(params, objective=objective), d, args.rounds, valid_sets=[v], callbacks=stop)

    print(f'{len(q)} training rows from {args.train} ({time.time() - t0:.0f} s)', flush=True)
    everything = np.ones(len(q), bool)
    t0 = time.time()
    plain = fit('l2', everything, q)
    t_plain = time.time() - t0
    t0 = time.time()
    seal = fit('cross_entropy', everything, s)
    seals = s > 0
    q_s = np.log1p(np.clip((q - (1 - s) * F_N) / np.maximum(s, 1e-6), 0, F_N))
    quality = fit('l2', seals, q_s, weight=s)
    t_seal = time.time() - t0
    print(f'plain: {plain.best_iteration} trees, {t_plain:.0f} s; seal-quality: '
          f'{seal.best_iteration} + {quality.best_iteration} trees, {t_seal:.0f} s', flush=True)
    report = {'train': args.train, 'rows': int(len(q)), 'fit_s': {'plain': t_plain, 'seal-quality': t_seal}, 'sets': {}}
    head = f'{"set":<24} {"model":<13} {"all / sealed / fully":>22} {"top-10":>7} {"regret@1":>9} {"(>5 N)":>6} {"rel":>6} {"rmse":>6} {"sure":>6}'
    print(head)
    for folder in args.test:
        xt, qt, st = load(folder)
        t0 = time.time()
        p = seal.predict(xt, num_threads=args.threads)
        pred = (1 - p) * F_N + p * np.expm1(quality.predict(xt, num_threads=args.threads))
        score_s = time.time() - t0
        plain_pred = plain.predict(xt, num_threads=args.threads)
        res = {'plain': metrics(plain_pred, qt, st),
               'seal-quality': metrics(pred, qt, st, seal=p.astype(np.float32)),
               'score_s_per_2000': score_s / len(qt) * 2000}
        name = os.path.basename(os.path.normpath(folder))
        if args.cnn:
            cnn = load_cnn(os.path.join(args.cnn, f'{name}.csv'), qt)
            both = np.expm1((np.log1p(np.maximum(cnn['prediction'], 0)) + np.log1p(np.maximum(pred, 0))) / 2)
            res['cnn'] = metrics(cnn['prediction'], qt, st, seal=cnn.get('seal_probability'))
            res['ensemble'] = metrics(both, qt, st, seal=None if 'seal_probability' not in cnn
                                      else ((cnn['seal_probability'] + p) / 2).astype(np.float32))
        report['sets'][folder] = res
        if args.predictions:
            os.makedirs(args.predictions, exist_ok=True)
            path = os.path.join(args.predictions, f'{name}.csv')
            table = np.column_stack([np.arange(len(qt)), qt, st, plain_pred, pred, p])
            np.savetxt(path + '.tmp', table, delimiter=',', fmt=['%d'] + ['%.7g'] * 5,
                       header='row,quality,sealed_fraction,plain,prediction,seal_probability', comments='')
            os.replace(path + '.tmp', path)
        for model in ['plain', 'seal-quality', 'cnn', 'ensemble']:
            if model not in res:
                continue
            m = res[model]
            print(f'{folder:<24} {model:<13} {m["spearman"]:.3f} / {m["spearman_sealed"]:.3f} / '
                  f'{m["spearman_fully_sealed"]:.3f} {m["top10_precision"]:>7.3f} {m["regret_at_1"]:>9.2f} '
                  f'{m["catastrophic"]:>6} {m["rel_error"]:>6.3f} {m["rmse"]:>6.2f} '
                  f'{m.get("sure_pick", float("nan")):>6.2f}', flush=True)
    if args.out:
        tmp = args.out + '.tmp'
        with open(tmp, 'w') as f:
            json.dump(report, f, indent=1)
        os.replace(tmp, args.out)


if __name__ == '__main__':
    main()
