"""Tiny policy nets shared by the policy, sim and latency tests: every family's `tiny` preset
(wam.policies.<family>.config.PRESETS), selected by `meta.preset`.

Small enough to build and run any registered policy on one CPU thread in well under a
second; image size and task are left to each test package.
"""

TINY_MODEL = ("meta.preset=tiny",)
