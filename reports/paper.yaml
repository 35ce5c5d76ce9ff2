# Report definition for `wam report --definition reports/paper.yaml` (the default).
# Which tables and figures are written, the main study, the bootstrap and the tasks' labels.
# The policies' order, labels and roles (the main method every ablation is compared with, the
# vision-only baseline the latency table is relative to) come from the policy registry
# (wam/policies/registry.py); `reference_variant`, `latency_reference`, `method_order` and
# `labels` here would replace them.
outputs:
  - success_table      # Table I form: tasks x methods, best-during-training AND final
  - heldout_table      # held-out chunk error (mm) beside the constant and nearest-neighbour references
  - ablation_figure    # Fig. ablation (a)-(d) form: one panel per `wam.study`
  - learning_curves    # eval/success_rate and train/loss vs step, mean +- std band over seeds
  - latency_table      # Table III form, from runs tagged wam.role=latency
  - statistics         # IQM with stratified-bootstrap 95% CI; paired ablation deltas
  - claims             # one verdict line per claim below
main_study: policies          # the Table I comparison (ablations/policies.yaml); "" always counts too
bootstrap:
  resamples: 2000
  seed: 0
labels:
  usb_insertion: USB Insertion
# The paper's claims the `claims` output gives a verdict on (agree / disagree / unresolved, with
# the interval and the data a resolved answer needs; wam/report/claims.py). A claim whose
# variants a sweep did not run is listed as "not run here".
# Success claims compare best success rates, paired by (task, seed). Table I's ordering is that
# of the paper's mean over its nine simulated tasks (Agile-WAM 67.9, VITA-VT 63.6, VITA 59.3,
# DP-VT 40.9, Tactile-WAM 38.3, DP 28.9 %), tested pair by adjacent pair, plus touch within the
# diffusion family. The ablation figure gives no numbers, so (a)-(c) cite the paper's text.
# Latency claims: Table III's ratios were measured on an RTX 4090; on another device the ratios
# move (a CPU runs 100 denoising steps relatively slower), so what is tested is the paper's
# wording: "comparable to VITA" as at most 1.5x, and "up to 40x higher [control frequency] than
# DP" as at least 10x, an order of magnitude; the paper's own ratio is printed beside each.
claims:
  success:
    - {claim: Table I ordering, better: agile_wam, than: vita_vt, paper: "67.9 vs 63.6 % (nine-task mean)"}
    - {claim: Table I ordering, better: vita_vt, than: vita, paper: "63.6 vs 59.3 %"}
    - {claim: Table I ordering, better: vita, than: dp_vt, paper: "59.3 vs 40.9 %"}
    - {claim: Table I ordering, better: dp_vt, than: tactile_wam, paper: "40.9 vs 38.3 %"}
    - {claim: Table I ordering, better: tactile_wam, than: dp, paper: "38.3 vs 28.9 %"}
    - {claim: "Table I: touch helps DP", better: dp_vt, than: dp, paper: "40.9 vs 28.9 %"}
    - {claim: (a) world modelling, better: agile_wam, than: no_prediction, paper: "outperforms the baseline without joint action-future modeling"}
    - {claim: (a) not capacity, better: agile_wam, than: enlarged_latent_no_wm, paper: "the improvement mainly comes from joint action-future modeling rather than the larger latent space"}
    - {claim: (b) modalities, better: vt_predict_both, than: vt_predict_vis, paper: "removing the prediction of either modality degrades performance"}
    - {claim: (b) modalities, better: vt_predict_both, than: vt_predict_tac, paper: "removing the prediction of either modality degrades performance"}
    - {claim: (b) vision only, better: v_predict_vis, than: v_no_prediction, paper: "visual world modeling improves performance in the vision-only setting"}
    - {claim: (c) horizons, better: multi_horizon, than: next_frame, paper: "using the same prediction horizon for vision and tactile consistently degrades performance"}
    - {claim: (c) horizons, better: multi_horizon, than: same_long, paper: "using the same prediction horizon for vision and tactile consistently degrades performance"}
  latency:
    - {claim: Table III, policy: agile_wam, reference: vita, at_most: 1.5, paper: 1.07}
    - {claim: Table III, policy: vita_vt, reference: vita, at_most: 1.5, paper: 1.08}
    - {claim: Table III, policy: dp, reference: agile_wam, at_least: 10, paper: 39.5}
    - {claim: Table III, policy: dp_vt, reference: agile_wam, at_least: 10, paper: 40.6}
    - {claim: Table III, policy: tactile_wam, reference: agile_wam, at_least: 10, paper: 61.5}
