"""Progress bars for the library's host-side loops (continuation, fitting), in the style of
diffrax's `TqdmProgressMeter` (plain `tqdm`: a text bar on stderr, which a notebook shows
under the cell and stores with its outputs)."""


class _NoBar:
    def update(self, n=1):
        pass

    def set_postfix_str(self, s):
        pass

    def close(self):
        pass


def progress_bar(enabled: bool, *, total: int | None, desc: str, unit: str):
    """A `tqdm.tqdm` bar when `enabled`, else an object with the same methods that does nothing.

    Arguments:
        enabled: whether to show a bar.
        total: the most updates the loop makes (its bar's 100 %), or None when unknown.
        desc: the label in front of the bar.
        unit: what one update counts.
    """
    if not enabled:
        return _NoBar()
    import tqdm

    return tqdm.tqdm(total=total, desc=desc, unit=unit, dynamic_ncols=True)
