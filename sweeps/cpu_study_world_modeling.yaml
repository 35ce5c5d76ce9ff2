# Ablation (a), world modelling vs capacity, alone at the laptop study's budget; the
# counterpart of sweeps/paper_world_modeling.yaml (sweeps/cpu_study.yaml runs it beside the
# main comparison; in the same experiment these trials are reused, not run twice).
name: cpu_study_world_modeling
experiment: agile-wam-cpu-study
base: cpu_study
variants:
  - from: ../ablations/world_modeling.yaml
tasks: [peg_insertion, gear_assembly]
seeds: [0, 1, 2]
resources: {cpu: 1, gpu: 0}
concurrency: 2
max_failures: 1
