#!/usr/bin/env python3
"""Transcribes Tables 1-5 of ../shared/paper/brain-sad.tex into baselines/paper/table{1..5}.csv:
one row per (method, metric) with the published mean and std ("a +- b" cells). Run once; the
CSVs are committed, and this script records how they were made."""
import csv
import os
import re
import sys

TEX = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..", "..", "shared", "paper", "brain-sad.tex")
OUT = os.path.join(os.path.dirname(__file__), "..", "baselines", "paper")
LABELS = {"tab:ablation_scene_a": (1, "A"), "tab:ablation_scene_b": (2, "B"), "tab:comparison_scene_b": (3, "B"),
          "tab:comparison_scene_c": (4, "C"), "tab:continuous_stress": (5, "stress")}


def clean(cell):
    cell = cell.replace("\\tau", "tau")
    cell = re.sub(r"\\cellcolor\{[^}]*\}", "", cell)
    cell = re.sub(r"\\multirow\{[^}]*\}\{[^}]*\}\{(.*)\}", r"\1", cell)
    cell = re.sub(r"\\(textbf|textit|shortstack)\{", "{", cell)
    cell = cell.replace("$\\pm$", "+-").replace("$", "").replace("\\\\", " ")
    cell = re.sub(r"\\[a-zA-Z]+", "", cell)
    return re.sub(r"[{}]", "", cell).strip()


def main():
    tex = open(TEX).read()
    os.makedirs(OUT, exist_ok=True)
    for label, (number, scene) in LABELS.items():
        at = tex.index("\\label{%s}" % label)
        start = tex.index("\\begin{tabular}", at)
        end = tex.index("\\end{tabular}", start)
        lines = [l.strip() for l in tex[start:end].split("\n")]
        rows = [l for l in lines if "&" in l and l.endswith("\\\\")]
        header = [clean(c) for c in rows[0][:-2].split("&")]
        metrics = [re.sub(r"\s*[\u2191\u2193]?\(.*\)|\s*(downarrow|uparrow)", "", h).replace("downarrow", "").replace("uparrow", "").strip() for h in header]
        out_rows = []
        for r in rows[1:]:
            cells = [clean(c) for c in r[:-2].replace("\\&", " and ").split("&")]
            if number <= 2:
                key, method, values = cells[0], cells[1], list(zip(metrics[2:], cells[2:]))
            elif number <= 4:
                key, method, values = cells[0], cells[2], list(zip(metrics[3:], cells[3:]))
            else:
                key, method, values = cells[0], cells[1], list(zip(metrics[2:], cells[2:]))
            for metric, v in values:
                m = re.match(r"([-\d.]+)\s*\+-\s*([-\d.]+)", v)
                if m:
                    out_rows.append({"table": number, "scene": scene, "no": key, "method": method, "metric": metric.split()[0],
                                     "mean": m.group(1), "std": m.group(2)})
        path = os.path.join(OUT, f"table{number}.csv")
        with open(path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=["table", "scene", "no", "method", "metric", "mean", "std"])
            w.writeheader()
            w.writerows(out_rows)
        print(f"{path}: {len(out_rows)} cells")


if __name__ == "__main__":
    main()
