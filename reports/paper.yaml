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
main_study: policies          # the Table I comparison (ablations/policies.yaml); "" always counts too
bootstrap:
  resamples: 2000
  seed: 0
labels:
  usb_insertion: USB Insertion
