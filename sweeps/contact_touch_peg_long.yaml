# Run 6 of the contact setting's validation (reports/contact_touch_peg/): does a longer budget make
# touch matter? Run 5's sweep (DART demonstrations, sweeps/contact_touch_peg_dart.yaml) at 3x the
# training steps (6000 at batch 32: 192,000 samples of 100 demonstrations), evaluated every 1000
# steps. One seed first (one pair, ~30 min at concurrency 2 on 2 cores); add seeds to resolve it.
#   wam sweep run sweeps/contact_touch_peg_long.yaml && wam report sweeps/contact_touch_peg_long.yaml
name: contact_touch_peg_long
experiment: agile-wam-contact-dart
base: cpu_study
overrides:
  task.setting: contact
  horizon.execute: 4
  data.expert_noise_mm: 2.0
  train.steps: 6000
  train.checkpoint_every: 1000
  eval.every: 1000
variants:
  - from: ../ablations/policies.yaml
    only: [vita_vt, vita]
tasks: [peg_insertion]
seeds: [0]
resources: {cpu: 1, gpu: 0}
concurrency: 2
max_failures: 1
