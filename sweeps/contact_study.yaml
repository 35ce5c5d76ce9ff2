# The study on the `contact` task setting (reports/contact_study/), part 1: paper Table I (the six
# policies) and ablation (a), world modelling vs capacity, on peg, USB and gear, 3 seeds, with
# 50 rollouts per evaluation. The diffusion families (DP, DP-VT, Tactile-WAM) keep their recipe's
# 100 denoising steps. It resumes where it stopped, and runs in parts (`--task`, `--seed`).
# NOT RUN YET. The budget and recipe are those under which the setting's validation showed
# touch mattering (reports/contact_touch_peg/, run 11: sweeps/contact_touch_slide.yaml):
# 6000 steps with an evaluation every 1500, horizon.execute 4, 2 mm DART noise on the
# demonstrations' approach; the flow policies with standardised actions and their chunk
# autoencoder at 10x the learning rate (at cpu_study's own recipe it collapses:
# docs/findings.md; the diffusion families refuse mean_std with their clip, hence a recipe per
# family, each a `from` entry's delta); every touch policy reads both pads.
# Cost on the 2-core VM at concurrency 2: a flow trial 18 min on peg and USB, 31 min on the
# gear (run 11); the diffusion families' 100-step denoising is not measured on `contact` yet:
# run one of their trials first (`--task peg_insertion --seed 0`) and size the rollouts from it.
#   wam sweep run sweeps/contact_study.yaml && wam report sweeps/contact_study.yaml
name: contact_study
experiment: agile-wam-contact-study
base: cpu_study
overrides:
  task.setting: contact
  horizon.execute: 4
  data.expert_noise_mm: 2.0
  train.steps: 6000
  eval.every: 1500
variants:
  - from: ../ablations/policies.yaml          # the flow policies with touch
    only: [agile_wam, vita_vt]
    delta: {action.normalization: mean_std, model.action_ae_lr_scale: 10.0, obs.tactile_pad: both}
  - from: ../ablations/policies.yaml          # the flow policy without
    only: [vita]
    delta: {action.normalization: mean_std, model.action_ae_lr_scale: 10.0}
  - from: ../ablations/policies.yaml          # the diffusion families with touch
    only: [tactile_wam, dp_vt]
    delta: {obs.tactile_pad: both}
  - from: ../ablations/policies.yaml
    only: [dp]
  - from: ../ablations/world_modeling.yaml    # no_prediction = VITA-VT: runs once
    only: [no_prediction, enlarged_latent_no_wm]
    delta: {action.normalization: mean_std, model.action_ae_lr_scale: 10.0, obs.tactile_pad: both}
tasks: [peg_insertion, usb_insertion, gear_assembly]
seeds: [0, 1, 2]
budget: {eval_episodes: 50}
resources: {cpu: 1, gpu: 0}
concurrency: 2
max_failures: 2
latency: {image_sizes: [64], runs: 50, warmup: 10}
