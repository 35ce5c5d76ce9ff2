"""Config: defaults, presets, overrides, and errors that name the key and the file."""

import pytest

from wam.config import ConfigError, load_tree
from wam.configure import build_config, load_config
from wam.policies import FAMILIES, family_of, registered_policies


def test_defaults_are_the_paper_setting():
    config = load_config()
    assert (config.horizon.action, config.horizon.execute) == (16, 8)
    assert (config.horizon.vis, config.horizon.tac) == (8, 1)
    assert config.obs.image_size == 256
    assert config.model.flow_steps == 6
    assert config.data.val_fraction > 0  # every preset holds episodes out
    assert load_config("paper") == config.model_copy(update={"meta": config.meta})


def test_cpu_preset_and_dotted_overrides():
    config = load_config("cpu_small", ["loss.vis=0.25", "horizon.tac=2", "obs.tactile_pad=right"])
    assert config.meta.preset == "cpu_small"
    assert config.obs.image_size == 64 and config.model.velocity_width == 256  # the flow family's cpu_small
    assert config.loss.vis == 0.25 and config.horizon.tac == 2 and config.obs.tactile_pad == "right"


def test_a_family_rule_runs_when_the_config_is_built():
    with pytest.raises(ConfigError, match=r"cpu_small\.yaml.*predict\.tac=true needs obs\.tactile=true"):
        load_config("cpu_small", ["obs.tactile=false"])


def test_yaml_file_then_overrides_win(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("loss:\n  vis: 2.0\ntrain:\n  steps: 7\n")
    config = load_config(path, ["train.steps=9"])
    assert config.loss.vis == 2.0 and config.train.steps == 9


@pytest.mark.parametrize(
    "overrides, key",
    [
        (["loss.vsi=1"], "loss.vsi"),
        (["horizon.vis=-1"], "horizon.vis"),
        (["horizon.execute=17"], "horizon.execute"),
        (["train.steps=abc"], "train.steps"),
        (["policy.name=vitaa"], "policy.name"),
        (["obs.image_size=0"], "obs.image_size"),
        (["task.socket_yaw_deg=-5"], "task.socket_yaw_deg"),
        (["eval.batch=0"], "eval.batch"),
    ],
)
def test_bad_values_name_the_key_and_the_file(overrides, key):
    with pytest.raises(ConfigError) as info:
        load_config("cpu_small", overrides)
    message = str(info.value)
    assert key in message
    assert "cpu_small.yaml" in message


def test_typo_in_a_yaml_file_names_file_and_key(tmp_path):
    path = tmp_path / "typo.yaml"
    path.write_text("horizon:\n  actoin: 16\n")
    with pytest.raises(ConfigError, match=r"typo\.yaml.*horizon\.actoin"):
        load_config(path)


def test_invalid_yaml_reports_the_line(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("loss:\n  vis: [1, 2\n")
    with pytest.raises(ConfigError, match=r"broken\.yaml.*line \d+"):
        load_config(path)


def test_unknown_preset_lists_the_known_ones():
    with pytest.raises(ConfigError, match="cpu_small"):
        load_config("no_such_preset")


@pytest.mark.parametrize("name", registered_policies())
def test_policy_presets_are_applied(name):
    config = load_config(None, [f"policy.name={name}"])
    assert isinstance(config, family_of(name).config)
    for key, value in family_of(name).policies[name].items():
        assert config.flat()[key] == value


@pytest.mark.parametrize("family", FAMILIES, ids=lambda f: f.name)
@pytest.mark.parametrize("preset", ["paper", "cpu_small", "tiny"])
def test_every_family_builds_every_size_preset(family, preset):
    for name in family.policies:
        config = load_config(None, [f"policy.name={name}", f"meta.preset={preset}"])
        for key, value in family.presets.get(preset, {}).items():
            got = config.flat()[key]
            assert (list(got) if isinstance(got, tuple) else got) == value, key


def test_a_family_key_is_unknown_to_another_family():
    load_config(None, ["policy.name=agile_wam", "model.velocity_width=128"])
    with pytest.raises(ConfigError, match=r"unknown key 'model.velocity_width'"):
        load_config(None, ["policy.name=dp", "model.velocity_width=128"])


def test_contradicting_a_policy_preset_is_an_error():
    with pytest.raises(ConfigError, match="obs.tactile"):
        load_config(None, ["policy.name=vita", "obs.tactile=true"])


def test_presets_follow_the_final_policy_name():
    tree, source = load_tree("cpu_small", ["policy.name=vita"])
    tree["policy"]["name"] = "agile_wam"
    config = build_config(tree, source)
    assert config.obs.tactile is True and config.predict.vis is True


def test_flat_round_trip():
    config = load_config()
    assert build_config(config.to_dict()) == config
    flat = config.flat()
    assert flat["loss.fm"] == 1.0 and flat["horizon.action"] == 16
    assert all("." in key for key in flat)


def test_task_settings_fill_what_the_user_left_open():
    standard, laptop = load_config("cpu_small"), load_config("cpu_small", ["task.setting=laptop"])
    assert standard.task.socket_yaw_deg == 30.0 and laptop.task.socket_yaw_deg == 0.0  # laptop: sockets never turned
    documented = {  # the table of task settings in docs/simulation.md
        "clearance_mm": 4.0,
        "offset_mm": (0.5, 1.0),
        "target_spread_mm": 4.0,
        "socket_yaw_deg": 0.0,
        "start_spread_mm": 4.0,
    }
    assert {key: getattr(laptop.task, key) for key in documented} == documented
    mine = load_config("cpu_small", ["task.setting=laptop", "task.socket_yaw_deg=10"])
    assert mine.task.socket_yaw_deg == 10.0  # an explicit value wins over the setting's
