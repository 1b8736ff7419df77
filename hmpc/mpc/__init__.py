"""The two MPCs of the paper: the CD-MPC (closed-form centroidal dynamics, one step per key frame;
`cd`) and the WB-MPC (whole-body model, 20 ms steps; `wb`), and the hybrid schedule that runs them
(`schedule`: key frame switches, staggered WB-MPC threads, release of the newest solution)."""

from hmpc._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    'CentroidalMPC': 'hmpc.mpc.cd',
    'CDMPCOptions': 'hmpc.mpc.cd',
    'CDPlan': 'hmpc.mpc.cd',
    'WholeBodyMPC': 'hmpc.mpc.wb',
    'WBMPCOptions': 'hmpc.mpc.wb',
    'WBSolution': 'hmpc.mpc.wb',
    'HybridSchedule': 'hmpc.mpc.schedule',
    'SolveRecord': 'hmpc.mpc.schedule',
    'WBStart': 'hmpc.mpc.schedule',
})
