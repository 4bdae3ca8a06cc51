"""Shared test set-up: headless matplotlib, examples guard."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("HELILAB_TEST_EXAMPLES", "1")
