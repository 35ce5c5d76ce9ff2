# Ablation (c), prediction horizons, at the laptop study's budget (the `cpu_study` preset and
# the `laptop` task setting); the counterpart of sweeps/paper_horizons.yaml. multi_horizon is
# Agile-WAM's own config, so it reuses cpu_study's runs when those are in the same experiment.
#   wam sweep run sweeps/cpu_study_horizons.yaml && wam report sweeps/cpu_study_horizons.yaml
name: cpu_study_horizons
experiment: agile-wam-cpu-study
base: cpu_study
variants:
  - from: ../ablations/horizons.yaml
tasks: [peg_insertion, gear_assembly]
seeds: [0, 1, 2]
resources: {cpu: 1, gpu: 0}
concurrency: 2
max_failures: 1
