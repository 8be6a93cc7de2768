"""The robot and its uncertainty: URDF loading, payload, friction, the box, computed torque."""
