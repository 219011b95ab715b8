"""Arm hardware: the arm model, servo mapping, wire protocols, the link, a simulated arm, dispatch and capture."""
