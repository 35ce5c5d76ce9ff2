"""Run an exported policy (`wam export`) with onnxruntime and numpy only: no torch, no wam
training code, so it installs on a robot's computer.

    from wam.runtime import load_exported
    policy = load_exported("exported/agile_wam")
    chunk = policy.predict_action_chunk({"image": ..., "tactile": ..., "proprio": ...})  # (H, A)

    manifest     what an export directory holds and means (manifest.json), read and checked
    observation  an observation dict checked against the manifest and batched
    ddpm         the host's DDPM loop of the diffusion families, from the exported schedule
    onnx         the onnxruntime sessions of an ONNX export
    policy       ExportedPolicy: observation -> action chunk, for any exported graph backend
"""

from wam.runtime.manifest import ExportFormatError, Manifest
from wam.runtime.policy import ExportedPolicy, load_exported

__all__ = ["ExportFormatError", "ExportedPolicy", "Manifest", "load_exported"]
