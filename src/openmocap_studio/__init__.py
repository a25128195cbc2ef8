"""OpenMoCap Studio: an open-source optical motion-capture studio.

Layers (imports only go downward): ``gui`` → ``runtime`` → ``cameras`` /
``pipeline`` → ``io`` → ``model``. Everything below ``runtime`` is pure
numpy / OpenCV / SciPy and imports no Qt.
"""

__version__ = "0.1.0"
