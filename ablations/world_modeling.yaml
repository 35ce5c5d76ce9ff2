# Paper Fig. (a): does joint action-future modeling help, beyond the larger latent it needs?
study: world_modeling
title: "World modeling: joint action-future prediction vs. capacity"
variants:
  agile_wam:
    hypothesis: "Joint action-future prediction (vision h_vis=8, touch h_tac=1) gives the highest success rate."
    delta: {policy.name: agile_wam}
  no_prediction:
    hypothesis: "Without future latents (= VITA-VT) success drops on contact-rich tasks."
    delta: {policy.name: vita_vt}
  enlarged_latent_no_wm:
    hypothesis: "Keeping the enlarged latent but dropping L_vis and L_tac recovers little: the gain is from world modeling, not capacity."
    delta: {policy.name: agile_wam, predict.vis: true, predict.tac: true, loss.vis: 0.0, loss.tac: 0.0}
