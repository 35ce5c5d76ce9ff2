# The study on the `contact` task setting (reports/contact_study/), part 2: ablations (b),
# predicted modalities, and (c), prediction horizons, on peg and USB, 3 seeds, at the budget and
# recipe of sweeps/contact_study.yaml (same experiment: Agile-WAM's own config runs once and
# serves as every study's reference; every variant here is a flow policy). Its parts so far:
# vt_predict_vis on peg seed 0 (2026-12-25).
#   wam sweep run sweeps/contact_study_ablations.yaml && wam report sweeps/contact_study_ablations.yaml
name: contact_study_ablations
experiment: agile-wam-contact-study
base: cpu_study
overrides:
  task.setting: contact
  horizon.execute: 4
  data.expert_noise_mm: 2.0
  train.steps: 6000
  eval.every: 3000
  action.normalization: mean_std
  model.action_ae_lr_scale: 10.0
variants:
  - from: ../ablations/modalities.yaml        # with touch: both pads
    only: [vt_predict_both, vt_predict_vis, vt_predict_tac]
    delta: {obs.tactile_pad: both}
  - from: ../ablations/modalities.yaml
    only: [v_predict_vis, v_no_prediction]
  - from: ../ablations/horizons.yaml
    delta: {obs.tactile_pad: both}
tasks: [peg_insertion, usb_insertion]
seeds: [0, 1, 2]
budget: {eval_episodes: 50}
resources: {cpu: 1, gpu: 0}
concurrency: 2
max_failures: 2
