"""Matplotlib for the reports, on the file-only Agg backend (no display on
the machines that make them)."""
import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402



def save(fig, path, dpi=110):
    """Lays the figure out, writes it and frees it."""
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


__all__ = ["plt", "save"]
