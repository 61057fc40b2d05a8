"""The robot: the controller's own model (:mod:`.robot`: M, h, Jacobians from MuJoCo), the
plant behind the hardware-like interface (:mod:`.plant`) and the generated n-DoF chains
(:mod:`.chain`).

Imports nothing on purpose: the modules are imported where they are needed.
"""
