"""Device choice: auto picks what exists; an unavailable CUDA names the option."""

import pytest
import torch

from wam.device import resolve_device


def test_auto_and_cpu():
    expected = "cuda" if torch.cuda.is_available() else "cpu"
    assert resolve_device("auto", "train.device").type == expected
    assert resolve_device("cpu", "train.device") == torch.device("cpu")


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_missing_cuda_names_the_option():
    with pytest.raises(ValueError, match=r"train\.device=cuda"):
        resolve_device("cuda", "train.device")
