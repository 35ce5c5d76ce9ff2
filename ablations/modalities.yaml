# Paper Fig. (b): which future modalities to predict, with vision+touch input or vision only.
study: modalities
title: "Predicted modalities"
variants:
  vt_predict_both:
    hypothesis: "With vision+touch input, predicting both future latents is best (= Agile-WAM)."
    delta: {policy.name: agile_wam, predict.vis: true, predict.tac: true}
  vt_predict_vis:
    hypothesis: "Predicting only the visual future gives incomplete supervision under multimodal input."
    delta: {policy.name: agile_wam, predict.vis: true, predict.tac: false, loss.tac: 0.0}
  vt_predict_tac:
    hypothesis: "Predicting only the tactile future gives incomplete supervision under multimodal input."
    delta: {policy.name: agile_wam, predict.vis: false, predict.tac: true, loss.vis: 0.0}
  v_predict_vis:
    hypothesis: "With vision-only input, visual world modeling still improves over VITA."
    delta: {policy.name: agile_wam, obs.tactile: false, predict.vis: true, predict.tac: false, loss.tac: 0.0}
  v_no_prediction:
    hypothesis: "Vision-only without prediction (= VITA) is the weakest of the vision-only pair."
    delta: {policy.name: vita}
