"""Matplotlib for the reports, on the file-only Agg backend (no display on
the machines that make them)."""
import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["plt"]
