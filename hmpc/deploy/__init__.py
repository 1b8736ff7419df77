"""The deployment tree (`hmpc codegen`): the generated C of the models, the WB-MPC's targets and our
DDP, with a Makefile whose `test` target checks it without Python (`tree`); the same tree of any OCP
(`ocp_tree`)."""

from hmpc._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    'write_tree': 'hmpc.deploy.tree',
    'DeployResult': 'hmpc.deploy.tree',
    'write_ocp_tree': 'hmpc.deploy.ocp_tree',
})
