# The peg half of sweeps/contact_touch.yaml (same name, experiment and trials: what it finishes
# the full sweep skips), run first because it is the cheaper task.
# Does touch matter on the `contact` task setting? VITA-VT against VITA (the same flow policy
# without its tactile branch) on peg and USB insertion, 3 seeds each: 6 task x seed pairs, the
# setting's validation before any study runs on it (reports/contact_study/). `cpu_study`
# preset (64 px, 2000 steps, 20 rollouts every 500 steps) on the contact setting, executing 4 of
# each 16-step chunk before predicting again (the expert re-decides every step; 8 open-loop steps
# of its 0.5 mm slide overshoot a 2-3 mm offset). The held-touch
# control re-evaluates each VITA-VT trial's best checkpoint with its force fields frozen at the
# free-air reading: `wam eval <trial workdir>/checkpoints/best.pt --hold-touch --episodes 50`.
#   wam sweep run sweeps/contact_touch.yaml && wam report sweeps/contact_touch.yaml
name: contact_touch
experiment: agile-wam-contact
base: cpu_study
overrides: {task.setting: contact, horizon.execute: 4}
variants:
  - from: ../ablations/policies.yaml
    only: [vita_vt, vita]
tasks: [peg_insertion]
seeds: [0, 1, 2]
resources: {cpu: 1, gpu: 0}
concurrency: 2
max_failures: 1
