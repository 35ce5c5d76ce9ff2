# Run 10 of the contact setting's validation (reports/contact_touch_peg/): run 9
# (sweeps/contact_touch_peg_ae_long.yaml: standardised actions, the autoencoder at 10x the
# learning rate, 6000 steps) with VITA-VT reading both pads (obs.tactile_pad=both), 6 seeds.
# Run 9's VITA-VT (one pad) matched the expert's correction direction on 27 % of held-out
# correction steps (VITA 16 %, chance 16 %; 9 % with touch held), and the expert decides from
# the wrench of both pads (a linear probe: both pads 69 %, one pad 50 %).
#   wam sweep run sweeps/contact_touch_peg_both.yaml && wam report sweeps/contact_touch_peg_both.yaml
#   python benchmarks/contact_behaviour.py sweeps/contact_touch_peg_both.yaml [--split training]
#   python benchmarks/touch_control.py sweeps/contact_touch_peg_both.yaml
name: contact_touch_peg_both
experiment: agile-wam-contact-both
base: cpu_study
overrides:
  task.setting: contact
  task.touch_shift: true  # the shift, the contact setting's expert until run 11 (docs/contact-setting.md)
  horizon.execute: 4
  data.expert_noise_mm: 2.0
  action.normalization: mean_std
  model.action_ae_lr_scale: 10.0
  train.steps: 6000
  eval.every: 1500
variants:
  - name: vita_vt
    hypothesis: "VITA-VT reading both pads: the expert's correction comes from their wrench."
    delta: {policy.name: vita_vt, obs.tactile_pad: both}
  - from: ../ablations/policies.yaml
    only: [vita]
tasks: [peg_insertion]
seeds: [0, 1, 2, 3, 4, 5]  # seed 3 added after the first three, seeds 4-5 after that
resources: {cpu: 1, gpu: 0}
concurrency: 2
max_failures: 1
