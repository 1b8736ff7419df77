"""The choreography layer: the key-pose data model (`model`), reading user files (`files`), our YAML
format (`yaml_format`), Choreonoid .pseq import (`pseq`), resolving a CHOREO argument (`loading`)
and the interpolated reference motion with its centroidal references (`reference`)."""

from hmpc._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    'Choreography': 'hmpc.choreography.model',
    'concatenate': 'hmpc.choreography.model',
    'placed_after': 'hmpc.choreography.model',
    'max_joint_speed': 'hmpc.choreography.model',
    'upper_body_joints': 'hmpc.choreography.model',
    'load_choreography': 'hmpc.choreography.yaml_format',
    'import_pseq': 'hmpc.choreography.pseq',
    'load': 'hmpc.choreography.loading',
    'resolve_choreography': 'hmpc.choreography.loading',
    'builtin_choreographies': 'hmpc.choreography.loading',
    'choreography_dir': 'hmpc.choreography.loading',
    'BUILTIN_DANCE': 'hmpc.choreography.loading',
    'ReferenceMotion': 'hmpc.choreography.reference',
    'ReferenceTable': 'hmpc.choreography.reference',
})
