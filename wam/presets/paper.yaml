# The paper's setting (ManiFeel): 256 px wrist image, H=16, h=8, h_vis=8, h_tac=1,
# 6 Euler steps, VITA-sized velocity net, evaluation every 500 steps with 50 rollouts.
# GPU-scale: 40k steps per trial. These are also the built-in defaults of wam/config.py.
meta:
  preset: paper
