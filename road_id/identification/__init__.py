"""Road identifiers: the registry, the learned ones, the model-based smoother, streaming."""
