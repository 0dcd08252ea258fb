"""The package's version, in a leaf module so that any module can import it without importing
``pipeline`` itself (``pipeline/__init__`` re-exports it; pyproject reads it as
``pipeline.__version__``)."""

__version__ = "0.2.0"
