"""What FNI-RL does per 25-episode window of a run: endings, the mean speed over an episode's
last 50 steps, and its own signals (fni_q: min Q at the action; fni_fear and its violation
probability; fni_beta at the episode's end). Usage: python fni.py RUN_DIR... (pandas, pyarrow)."""
import glob
import sys

import pandas as pd

for run in sys.argv[1:]:
    run = run.rstrip('/')
    files = sorted(glob.glob(run + '/steps/ep-*.parquet'))
    if not files:
        continue
    rows = []
    for f in files:
        s = pd.read_parquet(f)
        rows.append({
            'episode': int(s.episode.iloc[0]), 'steps': len(s), 'last50_speed': s.speed.iloc[-50:].mean(),
            'q': s.fni_q.mean(), 'fear': s.fni_fear.mean(), 'p_violation': s.fni_p_violation.mean(),
            'beta': s.fni_beta.iloc[-1], 'abs_steer': s.steer.abs().mean(),
        })
    per = pd.DataFrame(rows)
    e = pd.read_parquet(run + '/episodes.parquet') if glob.glob(run + '/episodes.parquet') else None
    if e is not None:
        per = per.merge(e[['episode', 'ending']], on='episode', how='left')
    per['window'] = per.episode // 25
    print(run.split('/')[-1])
    agg = {'steps': 'mean', 'last50_speed': 'mean', 'q': 'mean', 'fear': 'mean', 'p_violation': 'mean',
           'beta': 'last', 'abs_steer': 'mean'}
    t = per.groupby('window').agg(agg)
    if 'ending' in per:
        t = t.join(per.groupby('window').ending.value_counts().unstack(fill_value=0))
    print(t.round(3).to_string())
