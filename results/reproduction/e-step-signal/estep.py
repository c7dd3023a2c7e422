# Review 18's finding 1, measured: what the E-step sees on the long-term steps of episodes
# LO-HI. Groups: danger = the last 3 s before a collision ending; pre = the 3 s before those;
# top = >= 16.5 m/s outside them; rest. Per group: the candidates' Q_R spread against the critics'
# disagreement, the slope of Q_R on the accelerate command, and the posterior's shift of it.
import sys, glob, pandas as pd, numpy as np
LO, HI = 100, 149
args = sys.argv[1:]
if args and args[0].startswith('--eps='):
    LO, HI = map(int, args[0][6:].split('-')); args = args[1:]
rows = []
for run in args:
    run = run.rstrip('/')
    ep = pd.read_parquet(run + '/episodes.parquet')
    fs = sorted(glob.glob(run + '/steps/ep-*.parquet'))
    cols = ['episode', 'step', 'time', 'speed', 'accel_cmd', 'long', 'q_spread', 'q_disagreement', 'q_accel_slope', 'accel_shift']
    d = pd.concat([pd.read_parquet(f, columns=cols) for f in fs])
    d = d[(d.episode >= LO) & (d.episode <= HI)]
    left = d.groupby('episode').time.transform('max') - d.time
    coll = d.episode.map(ep.set_index('episode').ending) == 'collision'
    d['group'] = np.where(coll & (left < 2.95), 'danger', np.where(coll & (left < 5.95), 'pre', np.where(d.speed >= 16.5, 'top', 'rest')))
    l = d[d.long.fillna(False).astype(bool)]
    name = run.split('/')[-1][:24]
    for g, x in l.groupby('group'):
        rows.append(dict(run=name, group=g, n=len(x), spread=x.q_spread.median(), disagree=x.q_disagreement.median(),
                         snr=(x.q_spread / x.q_disagreement).median(), slope=x.q_accel_slope.mean(),
                         slope_neg=(x.q_accel_slope < 0).mean() * 100, shift=x.accel_shift.mean(),
                         accel=x.accel_cmd.mean()))
print(pd.DataFrame(rows).round(3).to_string(index=False))
