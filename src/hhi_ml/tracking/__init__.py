"""MLflow: the store, run tags and provenance, decoders as MLflow models and the registry."""
