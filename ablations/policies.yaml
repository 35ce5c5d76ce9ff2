# The policies of the paper's main table that are implemented (dp, dp_vt, tactile_wam: planned).
study: policies
title: "Policies"
variants:
  agile_wam:
    hypothesis: "Agile-WAM: vision+touch input, joint action-future prediction; best success rate."
    delta: {policy.name: agile_wam}
  vita:
    hypothesis: "VITA: vision-only flow policy without prediction; weakest on touch-dependent tasks."
    delta: {policy.name: vita}
  vita_vt:
    hypothesis: "VITA-VT: + tactile input, no prediction; between VITA and Agile-WAM."
    delta: {policy.name: vita_vt}
  # dp:          {hypothesis: "Diffusion Policy, vision only", delta: {policy.name: dp}}         planned
  # dp_vt:       {hypothesis: "DP with a tactile ResNet-18", delta: {policy.name: dp_vt}}         planned
  # tactile_wam: {hypothesis: "TAAM in the tactile DP", delta: {policy.name: tactile_wam}}         planned
