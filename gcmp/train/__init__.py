"""GCMP training: config, data pipeline, accelerate loop, feature cache and checkpoints."""
