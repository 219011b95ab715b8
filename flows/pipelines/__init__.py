"""The pipelines: each flow's DAG declared once, the backend slots, the run config schema."""
