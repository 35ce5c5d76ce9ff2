# The README's first sweep: Agile-WAM vs. VITA-VT on peg insertion, one seed each, at a small
# slice of the laptop study (the `cpu_study` preset, `laptop` task setting), plus their
# batch-1 latency rows, so the report has every kind of output. About 5 minutes on 2 cores.
#   wam sweep plan sweeps/quickstart.yaml      # what will run, what is already done
#   wam sweep run sweeps/quickstart.yaml       # local Ray, MLflow store ./mlflow.db
#   wam report sweeps/quickstart.yaml          # -> reports/generated/quickstart/index.md
name: quickstart
experiment: agile-wam-quickstart
base: cpu_study
overrides: {data.demos: 60, train.log_every: 50, train.checkpoint_every: 300}
variants:
  - from: ../ablations/policies.yaml
    only: [agile_wam, vita_vt]
tasks: [peg_insertion]
seeds: [0]
budget: {steps: 900, eval_every: 300, eval_episodes: 10}
resources: {cpu: 1, gpu: 0}
concurrency: 2
max_failures: 1
latency: {image_sizes: [64], runs: 20, warmup: 5}
