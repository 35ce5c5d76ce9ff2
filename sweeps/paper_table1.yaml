# Paper Table 1 (simulation): the 9 tasks (those simulated so far) x policies x 3 seeds at the paper preset.
# 40k steps, eval every 500 steps with 50 rollouts; the best success rate is reported.
# Meant for a GPU cluster:  wam sweep run sweeps/paper_table1.yaml --address HEAD:6379 \
#                                --tracking-uri http://HEAD:5000
name: paper_table1
experiment: agile-wam-table1
base: paper
variants:
  - from: ../ablations/policies.yaml          # agile_wam, vita, vita_vt
  # planned (declared in wam.config, not implemented yet):
  # - {name: dp, hypothesis: "Diffusion Policy (vision only)", delta: {policy.name: dp}}
  # - {name: dp_vt, hypothesis: "DP with tactile input", delta: {policy.name: dp_vt}}
  # - {name: tactile_wam, hypothesis: "TAAM in the tactile DP", delta: {policy.name: tactile_wam}}
tasks:   # the paper's nine ManiFeel tasks; uncomment each once wam.sim.TASKS has it
  - peg_insertion
  - usb_insertion
  - power_plug_insertion
  - object_search
  # - gear_assembly          planned
  # - ball_sorting           planned
  # - bulb_screw             planned
  # - nut_bolt_threading     planned
  # - peg_reorientation      planned
seeds: [0, 1, 2]
budget: {steps: 40000, eval_every: 500, eval_episodes: 50}
resources: {cpu: 4, gpu: 1}
concurrency: 8
max_failures: 2
