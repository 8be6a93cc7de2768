"""Figures and the self-contained HTML animation."""
