"""Checkpoint files: bad input is a ValueError naming the file (no traceback at the CLI)."""

import pytest
import torch

from tests.policies.conftest import tiny_config
from wam.checkpoint import load_policy, read_checkpoint, save_checkpoint
from wam.policies import make_policy


@pytest.mark.parametrize(
    "content, message",
    [
        (b"", "broken.pt: the file is empty"),
        (b"model: agile_wam\nsteps: 10\n", "broken.pt: not a torch checkpoint"),
        (b"PK\x03\x04truncated zip", "broken.pt: cannot read as a weights-only torch checkpoint"),
    ],
)
def test_empty_text_or_truncated_files_are_one_line_errors(tmp_path, content, message):
    path = tmp_path / "broken.pt"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=message) as info:
        read_checkpoint(path)
    assert "\n" not in str(info.value)


def test_a_checkpoint_without_policy_weights_is_refused(tmp_path):
    path = save_checkpoint(tmp_path / "c.pt", {"config": tiny_config("vita").to_dict(), "step": 0})
    with pytest.raises(ValueError, match=r"c.pt: checkpoint lacks \['policy'\]"):
        load_policy(path)


def test_weights_of_another_architecture_are_refused(tmp_path):
    torch.manual_seed(0)
    weights = make_policy(tiny_config("agile_wam")).state_dict()
    path = save_checkpoint(tmp_path / "c.pt", {"config": tiny_config("vita").to_dict(), "step": 0, "policy": weights})
    with pytest.raises(ValueError, match="c.pt: 'policy' weights do not fit policy.name=vita"):
        load_policy(path)
