"""The discrete-time controller for a real control loop."""
