"""weatherfit evaluation harness: every agent x every scenario x both fidelities.

``python -m evaluation run ...`` (or :func:`evaluate` from Python) runs episodes (local
process pool or Ray) into a resumable results folder, for the baselines, the project's run
folders and your own agents (an SB3 model zip, or a ``module:factory`` returning a
:class:`Policy`); :func:`load_results`, :func:`relative_improvement`,
:func:`sim2real_drop` and :func:`summarize` analyse them as tidy DataFrames.
"""
from __future__ import annotations

from importlib import import_module
from typing import Any

# Public name -> module; imported on first use so that `import evaluation` stays cheap
# (worker processes must not pay for pandas/torch before they need them).
_EXPORTS = {
    "load_results": "evaluation.analysis",
    "relative_improvement": "evaluation.analysis",
    "sim2real_drop": "evaluation.analysis",
    "summarize": "evaluation.analysis",
    "ResultStore": "evaluation.store",
    "run_evaluation": "evaluation.runner",
    "evaluate": "evaluation.api",
    "Policy": "evaluation.policies",
    "SB3Policy": "evaluation.policies",
}


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'evaluation' has no attribute {name!r}")


__all__ = sorted(_EXPORTS)
