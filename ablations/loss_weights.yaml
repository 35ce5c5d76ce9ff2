# Paper Fig. (d): sensitivity to the visual and tactile prediction loss weights.
study: loss_weights
title: "Prediction loss weights (lambda_vis, lambda_tac)"
variants:
  vis0.5_tac0.5:
    hypothesis: "Halving both prediction weights weakens the world-model signal."
    delta: {policy.name: agile_wam, loss.vis: 0.5, loss.tac: 0.5}
  vis0.5_tac1:
    hypothesis: "A weaker visual term matters less than a weaker tactile term."
    delta: {policy.name: agile_wam, loss.vis: 0.5, loss.tac: 1.0}
  vis1_tac0.5:
    hypothesis: "A weaker tactile term costs success on contact-rich phases."
    delta: {policy.name: agile_wam, loss.vis: 1.0, loss.tac: 0.5}
  vis1_tac1:
    hypothesis: "Equal unit weights (the default) are near the best setting."
    delta: {policy.name: agile_wam, loss.vis: 1.0, loss.tac: 1.0}
  vis2_tac1:
    hypothesis: "Over-weighting the visual term pulls capacity away from the action."
    delta: {policy.name: agile_wam, loss.vis: 2.0, loss.tac: 1.0}
  vis1_tac2:
    hypothesis: "Over-weighting the tactile term pulls capacity away from the action."
    delta: {policy.name: agile_wam, loss.vis: 1.0, loss.tac: 2.0}
