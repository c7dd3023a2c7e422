# The tables of README.md and docs/learning.md: `tables.py signal RUNS_DIR` (the E-step signal per
# scene and group, seeds listed) and `tables.py sr LABEL RUNS_DIR [LABEL RUNS_DIR ...]` (SR per seed).
import os, sys, glob, subprocess, io
import pandas as pd
def estep(runs):
    out = subprocess.run([sys.executable, os.path.join(os.path.dirname(os.path.abspath(__file__)), 'estep.py')] + runs, capture_output=True, text=True).stdout
    return pd.read_fwf(io.StringIO(out))
def fmt(v, d): return ", ".join(f"{x:.{d}f}" for x in v)
def signal_table(runs_by_scene):
    print("| scene | group | spread / disagreement (median) | slope < 0 (% of steps) | posterior's shift of the accelerate command (mean) | accelerate command (mean) |")
    print("|---|---|---|---|---|---|")
    for scene, runs in runs_by_scene:
        d = estep(runs)
        for g in ['before', 'danger', 'top', 'rest']:
            x = d[d.group == ('pre' if g == 'before' else g)]
            print(f"| {scene} | {g} | {fmt(x.snr, 2)} | {fmt(x.slope_neg, 0)} | {fmt(x['shift'], 3)} | {fmt(x.accel, 2)} |")
def sr(run):
    e = pd.read_parquet(run + '/episodes.parquet')
    ev = glob.glob(run + '/eval/episodes.parquet')
    evs = (pd.read_parquet(ev[0]).ending == 'success').mean() * 100 if ev else float('nan')
    late = e.iloc[100:]
    return (e.ending[-50:] == 'success').mean() * 100, evs, late.short_share.mean() * 100
if __name__ == '__main__':
    which = sys.argv[1]
    if which == 'signal':
        signal_table([('A', sorted(glob.glob(sys.argv[2] + '/A-*[0-9a-f]'))), ('B', sorted(glob.glob(sys.argv[2] + '/B-*[0-9a-f]')))])
    else:
        print("| scene | variant | train SR last 50 (seeds 1, 2, 3) | eval SR | short-term share, episodes 100-149 (%, mean of the episodes') |")
        print("|---|---|---|---|---|")
        for label, d in zip(sys.argv[2::2], sys.argv[3::2]):
            for scene in 'AB':
                rs = [sr(r) for r in sorted(glob.glob(d + f'/{scene}-combo-01-full-r*[0-9a-f]'))]
                if rs:
                    print(f"| {scene} | {label} | {fmt([r[0] for r in rs], 0)} | {fmt([r[1] for r in rs], 0)} | {fmt([r[2] for r in rs], 1)} |")
