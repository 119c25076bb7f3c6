"""mfgait: learn the feedback gains of a humanoid gait with Multi-Fidelity Entropy Search."""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["Study", "__version__"]


def __getattr__(name: str):  # lazy, so `import mfgait` stays light
    if name == "Study":
        from mfgait.study import Study

        return Study
    raise AttributeError(name)
