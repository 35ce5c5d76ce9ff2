"""`wam export CHECKPOINT OUT_DIR`: a trained policy as graphs that run without this package's
training code (wam.runtime runs them with onnxruntime and numpy only).

    graphs    trace a policy's InferenceGraphs (wam.policies.base) to ONNX or torch.export (pt2)
    manifest  the manifest.json describing the observations, the action layout, the horizons
    parity    the exported chunks against the PyTorch chunks on real observations from a store
    pt2       a pt2 export run through wam.runtime's ExportedPolicy, under torch
    write     the whole export, written to a temporary folder and moved into place only when
              parity holds: a failed check leaves nothing at OUT_DIR
    commands  the CLI

Importing the package loads no torch; its modules do.
"""
