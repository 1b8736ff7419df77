"""The closed loop: inverse-dynamics torques (`control`), the hybrid controller in simulation time
(`hybrid`) and on real threads (`realtime`), the MuJoCo simulation (`sim`) and its terrain (`terrain`), support
polygons and ZMP (`support`), what a run records (`run_log`) and the dance loop itself (`dance`)."""

from hmpc._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    'DanceResult': 'hmpc.loop.dance',
    'HybridController': 'hmpc.loop.hybrid',
    'HybridOptions': 'hmpc.loop.hybrid',
    'RealtimeController': 'hmpc.loop.realtime',
    'InverseDynamics': 'hmpc.loop.control',
    'Simulation': 'hmpc.loop.sim',
    'SimConfig': 'hmpc.loop.sim',
    'TerrainBox': 'hmpc.loop.terrain',
    'terrain_boxes': 'hmpc.loop.terrain',
})
