# The study on the `contact` task setting (reports/contact_study/), part 2: ablations (b),
# predicted modalities, and (c), prediction horizons, on peg and USB, 3 seeds, at the same
# budget as sweeps/contact_study.yaml (same experiment: Agile-WAM's own config runs once and
# serves as every study's reference).
# Before running: the recipe note at the top of sweeps/contact_study.yaml.
#   wam sweep run sweeps/contact_study_ablations.yaml && wam report sweeps/contact_study_ablations.yaml
name: contact_study_ablations
experiment: agile-wam-contact-study
base: cpu_study
overrides: {task.setting: contact}
variants:
  - from: ../ablations/modalities.yaml
  - from: ../ablations/horizons.yaml
tasks: [peg_insertion, usb_insertion]
seeds: [0, 1, 2]
budget: {eval_episodes: 50}
resources: {cpu: 1, gpu: 0}
concurrency: 2
max_failures: 2
