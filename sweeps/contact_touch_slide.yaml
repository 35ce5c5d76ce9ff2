# Run 11 of the contact setting's validation (reports/contact_touch_peg/): run 10
# (sweeps/contact_touch_peg_both.yaml: the autoencoder fix, 6000 steps, VITA-VT on both pads)
# with the slide-only expert (task.touch_shift: false, since run 11 the setting's own), on peg
# and USB insertion, then the gear. On USB the shift leaves 22 % of steps in contact, under the
# setting's 25 %; the slide alone 35 %. The shift was brought in (run 7) for an autoencoder
# that dropped one-step corrections; that autoencoder was collapsed, and is fixed since run 8.
# The shift's later steps follow a plan made at the first contact, which a single observation
# does not show: the touch probe on its correction steps reads 69 % (both pads), against 90 %
# for the slide-only expert's (docs/contact-setting.md).
# Run in parts: seed 0 of the three tasks first, then peg and USB at seeds 1 and 2
# (`--task peg_insertion --task usb_insertion --seed 1 --seed 2`, about 18 min a trial); the
# gear's seeds 1 and 2 (31 min a trial) are what a plain run of this file still adds.
#   wam sweep run sweeps/contact_touch_slide.yaml && wam report sweeps/contact_touch_slide.yaml
#   python benchmarks/contact_behaviour.py sweeps/contact_touch_slide.yaml [--split training]
#   python benchmarks/touch_control.py sweeps/contact_touch_slide.yaml
name: contact_touch_slide
experiment: agile-wam-contact-slide
base: cpu_study
overrides:
  task.setting: contact
  task.touch_shift: false
  horizon.execute: 4
  data.expert_noise_mm: 2.0
  action.normalization: mean_std
  model.action_ae_lr_scale: 10.0
  train.steps: 6000
  eval.every: 1500
variants:
  - name: vita_vt
    hypothesis: "VITA-VT reading both pads: the expert's slide comes from their wrench."
    delta: {policy.name: vita_vt, obs.tactile_pad: both}
  - from: ../ablations/policies.yaml
    only: [vita]
tasks: [peg_insertion, usb_insertion, gear_assembly]  # the gear added after the first two
seeds: [0, 1, 2]
resources: {cpu: 1, gpu: 0}
concurrency: 2
max_failures: 1
