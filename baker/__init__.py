"""vismap baker: offline visibility maps (Neulander) and cosine-filtered environments."""

__version__ = "0.1.0"
