# Run 8 of the contact setting's validation (reports/contact_touch_peg/): run 7
# (sweeps/contact_touch_peg_shift.yaml) with an action autoencoder that learns. Run 7's
# autoencoders reconstructed chunks no better than the best constant chunk (L1 0.038 against
# 0.038, min-max units), so both policies decoded about one chunk whatever they saw. Trained
# alone on this store, the autoencoder learns with standardised actions and a 10x learning
# rate (benchmarks/action_autoencoder_fit.py); this run gives both to the policies.
#   wam sweep run sweeps/contact_touch_peg_ae.yaml && wam report sweeps/contact_touch_peg_ae.yaml
#   python benchmarks/contact_behaviour.py sweeps/contact_touch_peg_ae.yaml
name: contact_touch_peg_ae
experiment: agile-wam-contact-ae
base: cpu_study
overrides:
  task.setting: contact
  task.touch_shift: true  # the shift, the contact setting's expert until run 11 (docs/contact-setting.md)
  horizon.execute: 4
  data.expert_noise_mm: 2.0
  action.normalization: mean_std
  model.action_ae_lr_scale: 10.0
variants:
  - from: ../ablations/policies.yaml
    only: [vita_vt, vita]
tasks: [peg_insertion]
seeds: [0]
resources: {cpu: 1, gpu: 0}
concurrency: 2
max_failures: 1
