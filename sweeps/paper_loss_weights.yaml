# Paper Fig. (d), the loss weights ablation, at the paper preset (GPU cluster):
#   wam sweep run sweeps/paper_loss_weights.yaml --address HEAD:6379 --tracking-uri http://HEAD:5000
# Agile-WAM itself comes from the same experiment's Table I runs when those exist (identical
# configs run once: the sweep reuses a FINISHED run with the same config hash).
name: paper_loss_weights
experiment: agile-wam-table1
base: paper
variants:
  - from: ../ablations/loss_weights.yaml
tasks: [peg_insertion, usb_insertion, power_plug_insertion, gear_assembly, object_search,
        bulb_screw, nut_bolt_threading, peg_reorientation, ball_sorting]
seeds: [0, 1, 2]
budget: {steps: 40000, eval_every: 500, eval_episodes: 50}
resources: {cpu: 4, gpu: 1}
concurrency: 8
max_failures: 2
