# Laptop-scale preset for 2 CPU cores: small images, a short training budget. Each policy
# family adds its own narrower nets for this preset (the `PRESETS` table in its config
# module). Reports state that they were produced with this preset.
meta:
  preset: cpu_small
obs:
  image_size: 64
data:
  demos: 20
train:
  steps: 300
  batch_size: 16
  lr: 3.0e-4
  warmup_steps: 20
  log_every: 10
  checkpoint_every: 100
  ema_decay: 0.99
  threads: 1
eval:
  every: 100
  episodes: 10
