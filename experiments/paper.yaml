# Everything the paper's Tables 1-5 need: the runs of the three specs, under results/paper.
name: paper
include: [ablations.yaml, comparison.yaml, stress.yaml]
