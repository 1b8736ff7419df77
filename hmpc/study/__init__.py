"""Studies of runs: the figures and timing tables of a run folder (`report`), videos (`video`), the
paper's study behind results/ (`reproduce`) and the benchmarks (`bench`)."""

from hmpc._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    'draw_run': 'hmpc.study.report',
    'timing_table': 'hmpc.study.report',
    'render_video': 'hmpc.study.video',
    'ReproduceOptions': 'hmpc.study.reproduce',
})
