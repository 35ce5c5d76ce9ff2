"""Device choice: auto picks what exists; an unavailable CUDA names the option; pinned memory
and the forked generators follow the device (decided from a torch.device, so a CPU-only
machine tests what a CUDA device gets)."""

import pytest
import torch

from wam.device import pins_memory, resolve_device, rng_devices, seeded_rng


def test_auto_and_cpu():
    expected = "cuda" if torch.cuda.is_available() else "cpu"
    assert resolve_device("auto", "train.device").type == expected
    assert resolve_device("cpu", "train.device") == torch.device("cpu")


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_missing_cuda_names_the_option():
    with pytest.raises(ValueError, match=r"train\.device=cuda"):
        resolve_device("cuda", "train.device")


def test_only_batches_bound_for_cuda_are_pinned():
    assert pins_memory(torch.device("cuda")) and pins_memory(torch.device("cuda", 1))
    assert not pins_memory(torch.device("cpu")) and not pins_memory(torch.device("meta"))


def test_the_generator_of_the_cuda_device_in_use_is_forked_and_no_other():
    assert rng_devices(torch.device("cuda")) == [0]
    assert rng_devices(torch.device("cuda", 1)) == [1]
    assert rng_devices(torch.device("cpu")) == [] and rng_devices(torch.device("meta")) == []


def test_seeded_rng_seeds_inside_and_the_callers_stream_goes_on_untouched():
    torch.manual_seed(5)
    expected_next = torch.rand(3)
    torch.manual_seed(5)
    with seeded_rng(torch.device("cpu"), 3):
        inside = torch.rand(3)
    torch.testing.assert_close(torch.rand(3), expected_next)
    torch.manual_seed(3)
    torch.testing.assert_close(torch.rand(3), inside)


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_seeded_rng_for_a_cuda_device_reaches_for_that_devices_generator():
    """Without a GPU, forking CUDA device 0's generator is torch's missing-driver error: the
    proof that work on a CUDA device forks its generator (a CPU-only fork raises nothing)."""
    with pytest.raises(RuntimeError, match="NVIDIA driver"):
        with seeded_rng(torch.device("cuda"), 0):
            pass
    with seeded_rng(torch.device("cpu"), 0):
        pass
