"""Command-line entry points: ``python -m train.train`` and ``python -m train.evaluate``."""
