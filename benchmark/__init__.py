"""Scoring, patch protocol, perturbations and the one-command runner of the Pointer-10K suite."""
