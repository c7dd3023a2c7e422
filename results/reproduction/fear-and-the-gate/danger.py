"""The danger table of README.md, from finished runs' step tables (pandas, pyarrow, scikit-learn).

python danger.py RUN_DIR...  prints per run, over training episodes 100-149, with "danger" the
last 30 steps (3 s, p_col's label horizon) of an episode that ended in a collision or off the
road:
- last-50 SR and eval SR;
- the short-term policy's share of the danger steps and of the other steps;
- the AUC of Fear and of p_col (the step table's columns) for danger, p_col's mean on danger steps
  and its median;
- the same for a logistic regression on the step's own sector distances and closing speeds, speed
  and pose, fitted on episodes 50-99 and scored on 100-149: how much of a crash within 3 s the
  current state already tells.
"""
import glob, os, sys
import numpy as np, pandas as pd
from sklearn.linear_model import LogisticRegression
from sklearn.metrics import roc_auc_score

H = 30


def steps(run, ep, first, last):
    rows = []
    for e in range(first, last):
        d = pd.read_parquet(os.path.join(run, 'steps', 'ep-%04d.parquet' % e))
        crash = ep.loc[ep.episode == e, 'ending'].iloc[0] in ('collision', 'off_road')
        d['danger'] = crash & (np.arange(len(d)) >= len(d) - H)
        rows.append(d)
    return pd.concat(rows)


print('| run | last-50 SR | eval SR | short-term share: danger / other (%) | AUC Fear | AUC p_col | p_col mean on danger / median | AUC logistic regression | its mean on danger / other |')
print('|---|---|---|---|---|---|---|---|---|')
for run in sorted(r for r in sys.argv[1:] if os.path.exists(os.path.join(r, 'episodes.parquet'))):
    ep = pd.read_parquet(os.path.join(run, 'episodes.parquet'))
    sr = 100 * (ep.ending[ep.episode >= 100] == 'success').mean()
    ev = pd.read_parquet(os.path.join(run, 'eval', 'episodes.parquet'))
    ev_sr = 100 * (ev.ending == 'success').mean()
    fit, test = steps(run, ep, 50, 100), steps(run, ep, 100, 150)
    feat = [c for c in test.columns if c.endswith('_dist') or c.endswith('_closing')] + ['speed', 'x', 'y', 'heading']
    mu, sd = fit[feat].values.mean(0), fit[feat].values.std(0) + 1e-9
    lr = LogisticRegression(max_iter=2000).fit((fit[feat].values - mu) / sd, fit.danger)
    p_lr = lr.predict_proba((test[feat].values - mu) / sd)[:, 1]
    y = test.danger.values
    short = ~test['long'].values
    print(f"| {os.path.basename(run)} | {sr:.0f} | {ev_sr:.0f} | {100 * short[y].mean():.0f} / {100 * short[~y].mean():.0f} "
          f"| {roc_auc_score(y, test.fear):.2f} | {roc_auc_score(y, test.p_col):.2f} "
          f"| {test.p_col[y].mean():.3f} / {test.p_col.median():.3f} | {roc_auc_score(y, p_lr):.2f} "
          f"| {p_lr[y].mean():.2f} / {p_lr[~y].mean():.2f} |")
