"""The engine, the pipelines and the command line."""
