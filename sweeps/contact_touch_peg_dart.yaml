# Run 5 of the contact setting's validation (reports/contact_touch_peg/): sweeps/contact_touch_peg.yaml
# with demonstrations collected under exploration noise (DART, data.expert_noise_mm: 2 mm std on
# the free-space approach, none once the part touches; the clean actions are recorded). Run 4's
# policies landed ~3.3 mm from the coarse estimate where the expert lands on it, so their contact
# phase started where no demonstration starts; the noisy approach scatters the expert's landing
# the same way and shows its touch-driven recovery from each landing.
#   wam sweep run sweeps/contact_touch_peg_dart.yaml && wam report sweeps/contact_touch_peg_dart.yaml
name: contact_touch_peg_dart
experiment: agile-wam-contact-dart
base: cpu_study
overrides: {task.setting: contact, horizon.execute: 4, data.expert_noise_mm: 2.0}
variants:
  - from: ../ablations/policies.yaml
    only: [vita_vt, vita]
tasks: [peg_insertion]
seeds: [0, 1, 2]
resources: {cpu: 1, gpu: 0}
concurrency: 2
max_failures: 1
