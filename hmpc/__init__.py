"""hmpc: humanoid optimal control prototyping with CasADi, and a hybrid-MPC dance in MuJoCo.

The main entry points, imported on first use (`import hmpc` itself imports neither CasADi nor MuJoCo, and the
formulations never import MuJoCo):

- robots: `Robot` (`Robot.load()`: the default robot), `RobotState`;
- choreographies: `load_choreography(spec, robot)` (a built-in name such as "part1", our YAML or a Choreonoid
  .pseq: `hmpc.choreography.load`), `Choreography`, `ReferenceMotion`;
- optimal control: `OCP`, `StageModel`, `TerminalModel`, `Constraint`, `Solution`, `make_solver(ocp, name)` of
  the back-ends `SOLVERS` (ddp, cddp, ipopt, fatrop) with `DDPOptions` / `NLPOptions`; the formulations stay in the
  top-level package `formulations` (`formulations.centroidal`, `formulations.whole_body`);
- generated C: `compile_functions` / `CFunction` (compiled and cached at run time), `write_ocp_tree` (the C
  tree of an OCP) and `write_tree` (a robot's, as `hmpc codegen`), with their `DeployResult`;
- the MPCs: `CentroidalMPC`, `CDMPCOptions`, `WholeBodyMPC`, `WBMPCOptions`;
- the dance: `dance` and its `HybridOptions`;
- `InputError`: bad user input (a one-line message naming the file).

See examples/ and the README's Python quick start.
"""

from hmpc._lazy import lazy_exports

__version__ = "0.1.0"

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    'Robot': 'hmpc.robot.model',
    'RobotState': 'hmpc.robot.state',
    'load_choreography': 'hmpc.choreography.loading:load',
    'Choreography': 'hmpc.choreography.model',
    'ReferenceMotion': 'hmpc.choreography.reference',
    'OCP': 'hmpc.ocp',
    'StageModel': 'hmpc.ocp',
    'TerminalModel': 'hmpc.ocp',
    'Constraint': 'hmpc.ocp',
    'Solution': 'hmpc.ocp',
    'make_solver': 'hmpc.solvers',
    'SOLVERS': 'hmpc.solvers',
    'DDPOptions': 'hmpc.solvers',
    'NLPOptions': 'hmpc.solvers',
    'compile_functions': 'hmpc.native.build',
    'CFunction': 'hmpc.native.build',
    'write_ocp_tree': 'hmpc.deploy.ocp_tree',
    'write_tree': 'hmpc.deploy.tree',
    'DeployResult': 'hmpc.deploy.tree',
    'CentroidalMPC': 'hmpc.mpc.cd',
    'CDMPCOptions': 'hmpc.mpc.cd',
    'WholeBodyMPC': 'hmpc.mpc.wb',
    'WBMPCOptions': 'hmpc.mpc.wb',
    'dance': 'hmpc.loop.dance',
    'HybridOptions': 'hmpc.loop.hybrid',
    'InputError': 'hmpc.errors',
})
