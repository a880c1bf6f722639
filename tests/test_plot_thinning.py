"""Long lines are drawn with the points their pixels show (`plotting.envelope_rows`,
`thin_lines`): every pixel column keeps its extremes, and the figure looks the same."""
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from vsloco.studies.plotting import envelope_rows, thin_lines


def _walk(n, seed=3):
    rng = np.random.default_rng(seed)
    return np.linspace(0.0, 70.0, n), np.cumsum(rng.normal(size=n))


def test_every_column_keeps_its_first_last_min_and_max():
    x, y = _walk(20000)
    rows = envelope_rows(x, y, 0.0, 70.0, 300)
    assert rows is not None and len(rows) < len(x) / 4
    col = np.floor(x * (300 / 70.0)).astype(int)
    kept = np.zeros(len(x), dtype=bool)
    kept[rows] = True
    for c in np.unique(col):
        idx = np.flatnonzero(col == c)
        assert kept[idx[0]] and kept[idx[-1]]
        assert y[idx][kept[idx]].min() == y[idx].min() and y[idx][kept[idx]].max() == y[idx].max()
    assert (np.diff(rows) > 0).all()  # in their order


def test_short_unsorted_or_nonfinite_lines_are_left_alone():
    x, y = _walk(500)
    assert envelope_rows(x, y, 0.0, 70.0, 300) is None  # fewer points than 4 per column
    x, y = _walk(20000)
    y[100] = np.nan
    assert envelope_rows(x, y, 0.0, 70.0, 300) is None
    assert envelope_rows(x[::-1].copy(), y, 0.0, 70.0, 300) is None


def _render(thin):
    x, y = _walk(30000, seed=5)
    fig = Figure(figsize=(6, 3), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot(x, y, lw=1.0)
    ax.plot(x, 0.5 * y + 3.0 * np.sin(x), lw=1.0)
    ax.plot(x[::500], y[::500], "v")  # markers are never thinned
    if thin:
        thin_lines(fig, 100)
    fig.canvas.draw()
    lines = [ln.get_xdata().size for ln in ax.get_lines()]
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(int), lines, (ax.get_xlim(), ax.get_ylim())


def test_thinned_figure_looks_the_same():
    full, n_full, lim_full = _render(False)
    thin, n_thin, lim_thin = _render(True)
    assert lim_thin == lim_full
    assert n_thin[0] < n_full[0] / 5 and n_thin[1] < n_full[1] / 5 and n_thin[2] == n_full[2]
    differs = (np.abs(full - thin).max(axis=2) > 64).mean()
    assert differs < 0.01, differs
