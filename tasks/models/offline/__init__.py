"""Offline default backends: each computes its answer with no key, GPU or download."""
