"""matplotlib for files only: the Agg backend (no screen needed) and one way to save a PNG."""


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (reports and benches run on headless machines)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def save_figure(fig, path, dpi=110, tight=True):
    """Write ``fig`` to ``path`` (PNG), close it and return ``path``. ``tight``: run
    ``tight_layout`` first (off for figures made with ``constrained_layout``)."""
    if tight:
        fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path
