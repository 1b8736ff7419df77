"""Studies of runs: the figures and timing tables of a run folder (`report`), videos (`video`), the
paper's study behind results/ (`reproduce`), the benchmarks (`bench`), batch studies on Ray (`study`, its figures
`study_figures`) and weight tuning with Optuna (`tune`)."""

from hmpc._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    'draw_run': 'hmpc.study.report',
    'timing_table': 'hmpc.study.report',
    'render_video': 'hmpc.study.video',
    'ReproduceOptions': 'hmpc.study.reproduce',
    'load_study': 'hmpc.study.study',
    'run_study': 'hmpc.study.study',
    'load_tune': 'hmpc.study.tune',
})
