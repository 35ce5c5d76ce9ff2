# The laptop study preset: one trial learns the `laptop` task setting within ~10 minutes on
# one CPU core (demonstrations, training and evaluation included). Each policy family adds
# its own small nets for this preset (the `PRESETS` table in its config module); the flow
# family uses 4-layer CNN encoders with spatial-softmax keypoints instead of ResNet-18s.
# Reports state the preset and the task setting, so these numbers are never mistaken for
# the paper's (256 px, ResNet-18 encoders, 40k steps, the standard task setting).
meta:
  preset: cpu_study
obs:
  image_size: 64
task:
  setting: laptop
data:
  demos: 100
  val_fraction: 0.1
train:
  steps: 2000
  batch_size: 32
  lr: 3.0e-4
  warmup_steps: 100
  log_every: 100
  checkpoint_every: 500
  ema_decay: 0.99
  threads: 1
eval:
  every: 500
  episodes: 20
