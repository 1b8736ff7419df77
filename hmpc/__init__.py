"""hmpc: humanoid optimal control prototyping with CasADi, and a hybrid-MPC dance in MuJoCo."""

__version__ = "0.1.0"
