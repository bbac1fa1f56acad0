"""Metrics, figures and reports. Figures import matplotlib lazily."""
