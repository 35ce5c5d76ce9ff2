# Paper Table I (simulation): every task in wam.sim.TASKS x the six policies x 3 seeds at the
# paper preset: 40k steps, evaluation every 500 steps with 50 rollouts, the best success rate
# reported. Meant for a GPU cluster:
#   wam sweep run sweeps/paper_table1.yaml --address HEAD:6379 --tracking-uri http://HEAD:5000
name: paper_table1
experiment: agile-wam-table1
base: paper
variants:
  - from: ../ablations/policies.yaml          # agile_wam, vita_vt, vita, tactile_wam, dp_vt, dp
tasks: [peg_insertion, usb_insertion, power_plug_insertion, gear_assembly, object_search,
        bulb_screw, nut_bolt_threading, peg_reorientation, ball_sorting]
seeds: [0, 1, 2]
budget: {steps: 40000, eval_every: 500, eval_episodes: 50}
resources: {cpu: 4, gpu: 1}
concurrency: 8
max_failures: 2
latency: {image_sizes: [256], runs: 50, warmup: 10}
