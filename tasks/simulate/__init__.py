"""Simulated data with ground truth: depth-camera captures of meshes, colour-wheel images, measures."""
