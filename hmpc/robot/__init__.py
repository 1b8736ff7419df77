"""The robot layer: a format-free robot description and its MJCF writer (`spec`), metadata (`meta`),
hmpc's whole-body state (`state`), the model in pinocchio and MuJoCo (`model`), symbolic kinematics
(`kinematics`), the self-check (`check`), robot import (Choreonoid .body: `body_import`, `body_reader`;
URDF: `urdf_import`; shared: `imported`, `meshes`, the metadata inference `infer` and joint `roles`) and
leg inverse kinematics (`leg_ik`). Names are imported on first use: the kinematics never pull in MuJoCo."""

from hmpc._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    'Robot': 'hmpc.robot.model',
    'DEFAULT_ROBOT': 'hmpc.robot.model',
    'resolve_metadata': 'hmpc.robot.model',
    'registered_robots': 'hmpc.robot.model',
    'RobotState': 'hmpc.robot.state',
    'RobotMeta': 'hmpc.robot.meta',
    'SIDES': 'hmpc.robot.meta',
    'RobotSpec': 'hmpc.robot.spec',
    'SymbolicKinematics': 'hmpc.robot.kinematics',
    'LegIK': 'hmpc.robot.leg_ik',
    'check_robot': 'hmpc.robot.check',
    'import_body': 'hmpc.robot.body_import',
    'import_urdf': 'hmpc.robot.urdf_import',
})
