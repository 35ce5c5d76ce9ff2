# Report definition for `wam report --definition reports/paper.yaml` (the default).
# Which tables and figures are written, in which order the methods appear, and their labels.
outputs:
  - success_table      # Table I form: tasks x methods, best-during-training AND final
  - heldout_table      # held-out chunk error (mm) beside the constant and nearest-neighbour references
  - ablation_figure    # Fig. ablation (a)-(d) form: one panel per `wam.study`
  - learning_curves    # eval/success_rate and train/loss vs step, mean +- std band over seeds
  - latency_table      # Table III form, from runs tagged wam.role=latency
  - statistics         # IQM with stratified-bootstrap 95% CI; paired ablation deltas
main_study: policies          # the Table I comparison (ablations/policies.yaml); "" always counts too
reference_variant: agile_wam   # every ablation panel starts with it; deltas are against it
latency_reference: vita        # 1.00x in the latency table (first policy when absent)
bootstrap:
  resamples: 2000
  seed: 0
method_order: [agile_wam, vita_vt, vita, tactile_wam, dp_vt, dp]
labels:
  agile_wam: Agile-WAM
  vita_vt: VITA-VT
  vita: VITA
  tactile_wam: Tactile-WAM
  dp_vt: DP-VT
  dp: DP
  usb_insertion: USB Insertion
