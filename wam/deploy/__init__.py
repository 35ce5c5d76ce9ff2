"""`wam run`: a policy drives a robot at a fixed rate, receding horizon, with timing figures.

    robot         the Robot protocol a lab implements (reset, observe, act; optional done,
                  success) and the check of what observe() returns
    policy        the chunk-policy protocol, Runner, and load_runner(TARGET): a checkpoint or
                  an export directory
    torch_policy  a checkpoint's PyTorch policy as a chunk policy
    loop          ControlLoop: fixed-rate ticks on absolute deadlines, synchronous or threaded
                  inference
    stats         what a run measured (per tick, per episode) and its CSV / JSON files
    sim_robot     the pybullet tasks as the reference Robot
    commands      the CLI

How to write a Robot for an arm, export a policy and run it: docs/robot.md.
"""
