# The six systems of the paper's main table (Table I) and inference-efficiency table (Table III).
study: policies
title: "Policies"
variants:
  agile_wam:
    hypothesis: "Agile-WAM: vision+touch input, joint action-future prediction; best success rate."
    delta: {policy.name: agile_wam}
  vita_vt:
    hypothesis: "VITA-VT: + tactile input, no prediction; between VITA and Agile-WAM."
    delta: {policy.name: vita_vt}
  vita:
    hypothesis: "VITA: vision-only flow policy without prediction; weakest flow policy on touch-dependent tasks."
    delta: {policy.name: vita}
  tactile_wam:
    hypothesis: "Tactile-WAM (TAAM in the tactile diffusion policy): touch-aware, but 100 denoising steps."
    delta: {policy.name: tactile_wam}
  dp_vt:
    hypothesis: "DP-VT: Diffusion Policy with a tactile ResNet-18; touch helps DP on contact-rich tasks."
    delta: {policy.name: dp_vt}
  dp:
    hypothesis: "Diffusion Policy, vision only: the slowest and, on touch-dependent tasks, the weakest."
    delta: {policy.name: dp}
