"""dmmgan: diverse 3D human motion prediction (pose and hip trajectory).

>>> from dmmgan import Predictor, StreamingPredictor, load_archive  # doctest: +SKIP
"""

__version__ = "0.1.0"

# The public API, imported on first use so that ``import dmmgan`` stays light.
_PUBLIC = {"Predictor": "dmmgan.predict", "Prediction": "dmmgan.predict",
           "StreamingPredictor": "dmmgan.streaming", "MultiPersonPredictor": "dmmgan.tracks",
           "load_archive": "dmmgan.data",
           "MotionArchive": "dmmgan.data"}
__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str):
    if name in _PUBLIC:
        import importlib

        return getattr(importlib.import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'dmmgan' has no attribute {name!r}")
