"""The compiled engine: its Python door (:mod:`.extension`) and its C++.

:mod:`.extension` is the one module that imports the extension
``robust_ctrl.native._stepper``, built by ``setup.py`` from the C++ beside it
(``module.cpp``: the bindings; ``dynamics``: Pinocchio over the engine's joint
types; ``body``, ``stepper``, ``loop``: the model, the physics, the closed
loop; ``common.hpp``, ``pybind.hpp``; ``law.hpp``: the interface every law's
compiled twin ``robust_ctrl/controllers/<law>.hpp`` implements), one
translation unit per ``.cpp`` and one for the laws (docs/building.md).
"""

from robust_ctrl.native.extension import (
    NativeLaw,
    compiled_laws,
    compiled_loop,
    law_rows,
    model_unsupported,
    native_available,
    native_body,
    nominal_calls,
)

__all__ = [
    "NativeLaw",
    "compiled_laws",
    "compiled_loop",
    "law_rows",
    "model_unsupported",
    "native_available",
    "native_body",
    "nominal_calls",
]
