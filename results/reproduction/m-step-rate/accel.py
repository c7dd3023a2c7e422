# How the long-term policy drives, per 25-episode window of each run directory given:
# the long-term steps' mean accelerate command (acc), the share of them braking (accel_cmd < 0,
# %), their mean speed (m/s) and the share at the ego's top speed (>= 16.5 m/s, %).
# Usage: python accel.py RUN_DIR [RUN_DIR ...]   (needs pandas and pyarrow)
import glob
import sys

import pandas as pd

for run in sys.argv[1:]:
    files = sorted(glob.glob(run.rstrip("/") + "/steps/ep-*.parquet"))
    d = pd.concat([pd.read_parquet(f, columns=["episode", "speed", "accel_cmd", "long"]) for f in files])
    d["w"] = d.episode // 25
    g = d[d.long].groupby("w").agg(
        acc=("accel_cmd", "mean"),
        brake=("accel_cmd", lambda s: (s < 0).mean() * 100),
        v=("speed", "mean"),
        top=("speed", lambda s: (s >= 16.5).mean() * 100),
    )
    print(run.rstrip("/").split("/")[-1])
    print(g.round(2).T.to_string())
