"""MJCF assets of dualarm_gym (shipped inside the wheel; located from this file)."""

from pathlib import Path

ASSETS_DIR = Path(__file__).resolve().parent
