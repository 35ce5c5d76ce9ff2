# Run 7 of the contact setting's validation (reports/contact_touch_peg/): run 5
# (sweeps/contact_touch_peg_dart.yaml) with the touch expert's shift. Runs 4-6's policies and
# their action autoencoders decoded the slide-only expert's correction (one-step spikes) as a
# plain descent (contact_behaviour.md); the shift puts the correction into consecutive, equal
# steps of the chunk that starts at the first contact (docs/contact-setting.md).
#   wam sweep run sweeps/contact_touch_peg_shift.yaml && wam report sweeps/contact_touch_peg_shift.yaml
#   python benchmarks/contact_behaviour.py sweeps/contact_touch_peg_shift.yaml
name: contact_touch_peg_shift
experiment: agile-wam-contact-shift
base: cpu_study
overrides:
  task.setting: contact
  task.touch_shift: true  # the shift, the contact setting's expert until run 11 (docs/contact-setting.md)
  horizon.execute: 4
  data.expert_noise_mm: 2.0
variants:
  - from: ../ablations/policies.yaml
    only: [vita_vt, vita]
tasks: [peg_insertion]
seeds: [0]  # one pair first; seeds 1 and 2 once its autoencoder decodes the shift (contact_behaviour.py)
resources: {cpu: 1, gpu: 0}
concurrency: 2
max_failures: 1
