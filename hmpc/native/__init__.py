"""Native code at run time: CasADi Functions generated to C, compiled with the system compiler into
shared libraries cached by content hash, and called back through ctypes (`build`). The deployment
tree that `hmpc codegen` writes is `hmpc.deploy`."""

from hmpc._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    'CFunction': 'hmpc.native.build',
    'BatchFunction': 'hmpc.native.build',
    'compile_functions': 'hmpc.native.build',
    'cache_root': 'hmpc.native.build',
})
