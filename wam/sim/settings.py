"""Named task settings: `task.setting` selects a set of task.* values, recorded in every run
and printed in every report, so a laptop number is never mistaken for the standard one.

- `standard`: each task's own ranges (clearance, the expert's 2-4 mm coarse estimate error,
  +-20 mm target placement, +-15 mm start spread): the setting the benchmarks describe.
- `laptop`: an easier setting sized so that a policy trained for minutes on one CPU core
  learns the task: a wider fixed clearance (for the threads: the engagement tolerance), a
  coarse estimate within the clearance (so the demonstrations rarely need a correction),
  the target placed within a few mm, so a 64 px wrist image and proprioception localise it
  well enough, and sockets never turned (task.socket_yaw_deg = 0).
- `contact`: a setting where touch decides (docs/contact-setting.md): the coarse estimate
  misses the hole by more than the clearance, the socket is let into a wide panel so the
  wrist view has no socket edges near contact, and after its first contact the expert
  corrects from the felt wrench alone (task.correction = touch, by sliding away from the felt
  contact: task.touch_shift = false); the camera does not see the hole (or shaft): the socket
  is drawn as a plain block with a printed mark at the coarse estimate (task.socket_view =
  mark), so the image shows where to go but never how far off that is. Built for the four
  insertion-like tasks of SETTING_TASKS; other tasks are refused at config time.

A value the user sets explicitly (e.g. task.clearance_mm) wins over the setting's.
"""

from __future__ import annotations

from typing import Any

SETTINGS: dict[str, dict[str, Any]] = {
    "standard": {},
    "laptop": {
        "task.clearance_mm": 4.0,
        "task.offset_mm": [0.5, 1.0],
        "task.target_spread_mm": 4.0,
        "task.start_spread_mm": 4.0,
        "task.socket_yaw_deg": 0.0,
    },
    "contact": {
        "task.correction": "touch",
        "task.socket_view": "mark",
        "task.offset_mm": [2.0, 3.0],
        "task.socket_width_mm": 240.0,
        "task.target_spread_mm": 4.0,
        "task.start_spread_mm": 4.0,
        "task.socket_yaw_deg": 0.0,
        # the expert only slides from its felt contacts; the shift by the expected miss
        # (task.touch_shift) shortens the contact phase below a quarter of the steps on USB,
        # the gear and the plug, and its later steps follow a plan one observation does not
        # show (docs/contact-setting.md)
        "task.touch_shift": False,
    },
}

# Per task, values that replace the generic ones of a setting.
TASK_OVERRIDES: dict[str, dict[str, dict[str, Any]]] = {
    # the plug leads with its grounding pin: a miss of 2-3 mm rests the pin alone on the rim of
    # its hole, readable as the peg's is (two blades side by side on their rims are not: one
    # carries most of the load and moves the felt centre of pressure across them)
    "power_plug_insertion": {"contact": {"task.clearance_mm": 0.6, "task.ground_pin": True}},
    # a 12 mm peg pressed down within ~2 mm of its hole drops in by itself, so a 2-3 mm miss is
    # often found by an imprecise approach alone; 4-5 mm needs the slide (and still rests the
    # peg on the rim: it overlaps the hole by 7-8 mm)
    "peg_insertion": {"contact": {"task.offset_mm": [4.0, 5.0]}},
}
# The tasks a setting is built for (a setting missing here serves every task).
SETTING_TASKS: dict[str, tuple[str, ...]] = {
    "contact": ("peg_insertion", "gear_assembly", "usb_insertion", "power_plug_insertion"),
}


# The tasks that can take each non-default value of a task key: the touch-correcting expert
# (task.correction) and the socket drawn as a plain block with a mark (task.socket_view).
VALUE_TASKS: dict[tuple[str, str], tuple[str, ...]] = {
    ("task.correction", "touch"): SETTING_TASKS["contact"],
    ("task.socket_view", "mark"): SETTING_TASKS["contact"],
    ("task.ground_pin", "True"): ("power_plug_insertion",),
}


def value_problem(task: str, key: str, value: str) -> str | None:
    """Why `task` cannot take `key`=`value` (a VALUE_TASKS entry), or None when it can."""
    tasks = VALUE_TASKS.get((key, value))
    if tasks is None or task in tasks:
        return None
    return f"{key}={value!r} needs one of {', '.join(tasks)}, not task {task!r}"


def setting_names() -> tuple[str, ...]:
    return tuple(SETTINGS)


def setting_values(task: str, setting: str) -> dict[str, Any]:
    """The dotted task.* values of `setting` for `task`; ValueError for an unknown setting or a
    task the setting is not built for."""
    if setting not in SETTINGS:
        raise ValueError(f"unknown task setting {setting!r}; expected one of: {', '.join(SETTINGS)}")
    if setting in SETTING_TASKS and task not in SETTING_TASKS[setting]:
        raise ValueError(f"task setting {setting!r} is built for {', '.join(SETTING_TASKS[setting])}, not {task!r}")
    return {**SETTINGS[setting], **TASK_OVERRIDES.get(task, {}).get(setting, {})}
