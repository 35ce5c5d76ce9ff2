"""Episode store, observation conversion, windowed sampler, normalisation stats, synthetic data."""
