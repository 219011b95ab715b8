"""Parametric meshes of tools and targets, with part labels, for twins and simulated captures."""
