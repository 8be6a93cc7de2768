"""Nonlinear simulation of the closed loop at every grid vertex, and its metrics."""
