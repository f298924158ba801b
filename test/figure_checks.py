"""What every figure of the package must carry: legends, axis labels, units."""


def assert_readable(fig) -> None:
    """Every panel has both axis labels (with a unit in brackets on the y axis) and every
    labelled line or bar of the figure is in a legend."""
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    legends += list(fig.legends)
    assert legends, 'no legend'
    shown = {t.get_text() for lg in legends for t in lg.get_texts()}
    for ax in fig.axes:
        assert ax.get_xlabel() and ax.get_ylabel(), ax.get_title()
        assert '[' in ax.get_ylabel() and ']' in ax.get_ylabel(), ax.get_ylabel()
        assert 'rad or 1' not in ax.get_ylabel()
        handles, labels = ax.get_legend_handles_labels()
        missing = [label for label in labels if label not in shown]
        assert not missing, (ax.get_title(), missing)
