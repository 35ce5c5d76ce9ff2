# The README's first sweep: Agile-WAM vs. VITA-VT on peg insertion, 2 seeds, laptop budget.
#   wam sweep plan sweeps/quickstart.yaml      # what will run, what is already done
#   wam sweep run sweeps/quickstart.yaml       # local Ray, MLflow store ./mlflow.db
#   wam sweep status sweeps/quickstart.yaml
name: quickstart
experiment: agile-wam-quickstart
base: cpu_small
overrides: {data.demos: 10}
variants:
  - from: ../ablations/policies.yaml
    only: [agile_wam, vita_vt]
tasks: [peg_insertion]
seeds: [0, 1]
budget: {steps: 150, eval_every: 75, eval_episodes: 5}
resources: {cpu: 1, gpu: 0}
concurrency: 2
max_failures: 1
