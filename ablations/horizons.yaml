# Paper Fig. (c): multi-horizon prediction vs. one horizon for both modalities.
study: horizons
title: "Prediction horizons (h_vis, h_tac)"
variants:
  multi_horizon:
    hypothesis: "Long visual (h_vis=8) and next-frame tactile (h_tac=1) targets match each modality's timescale."
    delta: {policy.name: agile_wam, horizon.vis: 8, horizon.tac: 1}
  next_frame:
    hypothesis: "Next-frame visual targets (h_vis=1) are nearly copies of the input: too little supervision."
    delta: {policy.name: agile_wam, horizon.vis: 1, horizon.tac: 1}
  same_long:
    hypothesis: "A long tactile horizon (h_tac=8) blurs abrupt contact changes."
    delta: {policy.name: agile_wam, horizon.vis: 8, horizon.tac: 8}
