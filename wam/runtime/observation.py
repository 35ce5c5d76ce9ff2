"""An observation dict checked against an export's manifest and given a batch axis.

The input is what `Policy.predict_action_chunk` takes, as numpy arrays in physical units:
one sample (each array exactly its manifest shape) or a batch (each array (B, *shape), the
same B). Keys the policy does not read are ignored, so a robot may hand over everything it
measures. Errors name the key, the shape found and the shape expected.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from wam.runtime.manifest import ObservationSpec


def batched_observation(
    obs: Mapping[str, np.ndarray], specs: tuple[ObservationSpec, ...], source: str
) -> tuple[dict[str, np.ndarray], bool]:
    """({name: (B, *shape) array of the spec's dtype}, whether the input was already batched).

    ValueError (naming `source`, the key and the shapes) for a missing key, a shape that is
    neither the sample's nor a batch of it, integer data where floats are expected (an image
    must be in [0, 1], not uint8 0..255), non-finite values, or keys that disagree on B."""
    missing = [s.name for s in specs if s.name not in obs]
    if missing:
        raise ValueError(
            f"{source}: observation lacks {missing} (has {sorted(obs)}; the policy reads {[s.name for s in specs]})"
        )
    out: dict[str, np.ndarray] = {}
    batch_sizes: dict[str, int | None] = {}
    for spec in specs:
        value = np.asarray(obs[spec.name])
        if np.issubdtype(np.dtype(spec.dtype), np.floating) and not np.issubdtype(value.dtype, np.floating):
            raise ValueError(
                f"{source}: observation '{spec.name}' is {value.dtype}, expected {spec.dtype} in {spec.unit}"
                + (" (divide uint8 pixels by 255)" if spec.name == "image" else "")
            )
        if value.shape == spec.shape:
            batch_sizes[spec.name], value = None, value[None]
        elif value.ndim == len(spec.shape) + 1 and value.shape[1:] == spec.shape:
            batch_sizes[spec.name] = value.shape[0]
        else:
            raise ValueError(
                f"{source}: observation '{spec.name}' has shape {value.shape}, expected {spec.shape} "
                f"or (B, {', '.join(map(str, spec.shape))}) ({spec.unit})"
            )
        if not np.isfinite(value).all():
            raise ValueError(f"{source}: observation '{spec.name}' contains NaN or inf")
        out[spec.name] = np.ascontiguousarray(value, dtype=spec.dtype)
    if len(set(batch_sizes.values())) > 1:
        raise ValueError(f"{source}: observation keys disagree on the batch (leading axis per key: {batch_sizes})")
    return out, next(iter(batch_sizes.values())) is not None
