"""The physics engine, pybullet, imported once for the whole process without its banner.

pybullet's C extension prints "pybullet build time: ..." with printf on the process's
standard error (file descriptor 2) when it is first imported, out of reach of sys.stderr:
a command (`wam eval`, `wam demos collect`) would then print a line that is not its own.
The modules of wam.sim that the others import first (env, bodies, robot, camera, thread,
occlusion) take pybullet from here, so the first import in a process is this quiet one, and
every later `import pybullet` finds the module already loaded.
"""

from __future__ import annotations

import os
import sys


def _import_quietly():
    """pybullet, imported while descriptor 2 points at /dev/null; an import error still raises."""
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 2)
    try:
        import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    return pybullet


p = _import_quietly()
