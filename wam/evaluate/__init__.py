"""Policy-aware evaluation: closed-loop success of trained policies (checkpoints or live
policies, wam.evaluate.closed_loop) and held-out metrics against demonstrations
(wam.evaluate.offline). The simulator side (wam.sim) only ever sees actor factories."""
