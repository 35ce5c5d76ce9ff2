# The study on the `contact` task setting (reports/contact_study/), part 1: paper Table I (the six
# policies) and ablation (a), world modelling vs capacity, on peg, USB and gear, 3 seeds, with
# 50 rollouts per evaluation. The diffusion families (DP, DP-VT, Tactile-WAM) keep their recipe's
# 100 denoising steps. It resumes where it stopped, and runs in parts (`--task`, `--seed`,
# `--variant`; a part plans the twins of its trials, as no_prediction = VITA-VT). Its parts so far
# (reports/contact_study/README.md): peg, seed 0, every variant (2026-12-24); the flow variants
# on peg, USB and gear, seeds 0-2; the diffusion families on USB and gear seed 0, on peg and
# USB seed 1 and on gear seeds 1-2 (2026-12-25).
# The budget and recipe are those under which the setting's validation showed
# touch mattering (reports/contact_touch_peg/, run 11: sweeps/contact_touch_slide.yaml):
# 6000 steps, horizon.execute 4, 2 mm DART noise on the demonstrations' approach; the flow
# policies with standardised actions and their chunk autoencoder at 10x the learning rate (at
# cpu_study's own recipe it collapses: docs/findings.md; the diffusion families refuse mean_std
# with their clip, hence a recipe per family, each a `from` entry's delta); every touch policy
# reads both pads. Two evaluations (eval.every 3000, run 11 had four), sized from the cost:
# measured 2026-12-24 on the 2-core VM beside two training trials, one thread, 64 px
# (`wam latency --config cpu_study --set task.setting=contact --image-size 64 --threads 1`):
# a policy call takes 6-8 ms for the flow policies, 130 ms for Tactile-WAM and 690 ms for DP
# and DP-VT, so a 50-rollout evaluation of a DP that fails (150 steps, 38 calls an episode)
# costs up to 50 x 38 x 0.69 s = 22 min of policy calls plus ~3 min of simulation; DP trains at
# 5.5 steps/s (18 min for 6000 steps). A trial then takes about 18 min (flow; gear 30), 30 min
# (Tactile-WAM) and 70 min (DP, DP-VT): the study's 63 trials about 19 h on 2 cores, in parts.
# Measured after peg seed 0: a DP's evaluations took 27-32 min each. From then on the diffusion
# families evaluate 25 episodes in lockstep (eval.batch 25: one forward pass answers the 25
# running episodes; the same starts, other noise samples from the same distribution;
# docs/simulation.md), measured by benchmarks/eval_lockstep.py at 7.8x the episodes per minute
# for DP and 1.9x for Tactile-WAM (2026-12-25, beside two trials). eval.batch is not in the
# config hash: peg seed 0's diffusion trials, evaluated one episode at a time, still count.
#   wam sweep run sweeps/contact_study.yaml && wam report sweeps/contact_study.yaml
name: contact_study
experiment: agile-wam-contact-study
base: cpu_study
overrides:
  task.setting: contact
  horizon.execute: 4
  data.expert_noise_mm: 2.0
  train.steps: 6000
  eval.every: 3000
variants:
  - from: ../ablations/policies.yaml          # the flow policies with touch
    only: [agile_wam, vita_vt]
    delta: {action.normalization: mean_std, model.action_ae_lr_scale: 10.0, obs.tactile_pad: both}
  - from: ../ablations/policies.yaml          # the flow policy without
    only: [vita]
    delta: {action.normalization: mean_std, model.action_ae_lr_scale: 10.0}
  - from: ../ablations/policies.yaml          # the diffusion families with touch
    only: [tactile_wam, dp_vt]
    delta: {obs.tactile_pad: both, eval.batch: 25}
  - from: ../ablations/policies.yaml
    only: [dp]
    delta: {eval.batch: 25}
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
