# Run 9 of the contact setting's validation (reports/contact_touch_peg/): run 8
# (sweeps/contact_touch_peg_ae.yaml) trained 3x longer. Run 8's autoencoders learned (L1 0.12-0.14
# against the best constant's 0.16) but neither policy fitted the expert's corrections even on
# its training episodes (direction match 13-19 %, chance 17 %), and both training losses and
# held-out chunk errors were still falling at step 2000 (free-air 1.07-1.09 mm per step).
#   wam sweep run sweeps/contact_touch_peg_ae_long.yaml && wam report sweeps/contact_touch_peg_ae_long.yaml
#   python benchmarks/contact_behaviour.py sweeps/contact_touch_peg_ae_long.yaml [--split training]
name: contact_touch_peg_ae_long
experiment: agile-wam-contact-ae-long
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
  - from: ../ablations/policies.yaml
    only: [vita_vt, vita]
tasks: [peg_insertion]
seeds: [0]
resources: {cpu: 1, gpu: 0}
concurrency: 2
max_failures: 1
