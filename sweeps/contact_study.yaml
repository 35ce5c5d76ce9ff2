# The study on the `contact` task setting (reports/contact_study/), part 1: paper Table I (the six
# policies) and ablation (a), world modelling vs capacity, on peg, USB and gear, 3 seeds, at
# the `cpu_study` preset (64 px, 2000 steps, an evaluation every 500 steps) with 50 rollouts
# per evaluation. The diffusion families (DP, DP-VT, Tactile-WAM) keep their recipe's 100
# denoising steps. It resumes where it stopped. NOT RUN YET: the setting's validation
# (docs/contact-setting.md) comes first. Cost measured on the 2-core VM (sweeps/contact_touch.yaml,
# 20 rollouts per evaluation): a flow trial took 18-26 min while a second trial, benchmarks and
# tests shared the machine (2.3-3.2 training steps/s); 50 rollouts per evaluation add about
# 2.5x the evaluation time. The diffusion families' 100-step denoising is not measured on
# `contact` yet: run one of their trials first and size the rollouts from it.
# BEFORE RUNNING (2026-12-24): at this budget the flow family's action autoencoder collapses
# (docs/findings.md). The recipe under which touch first mattered (reports/contact_touch_peg/,
# run 10) is standardised actions with the autoencoder at 10x the learning rate for the flow
# variants (action.normalization: mean_std, model.action_ae_lr_scale: 10; the diffusion families
# refuse mean_std with their clip, so per variant, not in `overrides`), obs.tactile_pad: both
# for the touch policies, and 6000 steps (18 min per flow trial at concurrency 2). Run 11
# (the slide-only expert, now the setting's own) learned it on peg and USB.
#   wam sweep run sweeps/contact_study.yaml && wam report sweeps/contact_study.yaml
name: contact_study
experiment: agile-wam-contact-study
base: cpu_study
overrides: {task.setting: contact}
variants:
  - from: ../ablations/policies.yaml          # agile_wam, vita_vt, vita, tactile_wam, dp_vt, dp
  - from: ../ablations/world_modeling.yaml
    only: [no_prediction, enlarged_latent_no_wm]   # no_prediction = VITA-VT: runs once
tasks: [peg_insertion, usb_insertion, gear_assembly]
seeds: [0, 1, 2]
budget: {eval_episodes: 50}
resources: {cpu: 1, gpu: 0}
concurrency: 2
max_failures: 2
latency: {image_sizes: [64], runs: 50, warmup: 10}
