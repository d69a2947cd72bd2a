"""The bottom floor: where artefacts are cached, safe file writes and provenance, stops (Ctrl-C,
SIGTERM), run-time switches, the worker pool, and arithmetic that rounds the same on every CPU."""
