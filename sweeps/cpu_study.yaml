# The first laptop study: the paper's three flow policies (Table I's Agile-WAM, VITA-VT,
# VITA) on two tasks, and ablation (a), world modelling vs capacity, on the same tasks;
# 3 seeds each, at the `cpu_study` preset (64 px, 4-layer CNN encoders, 2000 steps, 20
# evaluation rollouts every 500 steps) and the `laptop` task setting. One trial takes about
# 10 minutes on one core (demonstrations are collected once per task and shared);
# 24 trials at concurrency 2 take about 2 hours. It resumes where it stopped.
#   wam sweep run sweeps/cpu_study.yaml && wam report sweeps/cpu_study.yaml
# The committed report and its reading: reports/cpu_study/.
name: cpu_study
experiment: agile-wam-cpu-study
base: cpu_study
variants:
  - from: ../ablations/policies.yaml
    only: [agile_wam, vita_vt, vita]
  - from: ../ablations/world_modeling.yaml
    only: [no_prediction, enlarged_latent_no_wm]   # no_prediction = VITA-VT: runs once
tasks: [peg_insertion, gear_assembly]
seeds: [0, 1, 2]
resources: {cpu: 1, gpu: 0}
concurrency: 2
max_failures: 1
latency: {image_sizes: [64], runs: 50, warmup: 10}
