"""Symbolic CasADi formulations (centroidal, whole-body): pure functions from a robot
model and parameters to CasADi Functions and OCP stages. They never import MuJoCo."""
