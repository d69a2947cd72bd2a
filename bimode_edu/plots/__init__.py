"""Figures, one module per subject, on one style."""
