"""One exception hierarchy for everything that can be wrong with a user's input files.

The command line and the GUI catch :class:`InputError` (or its base, core's
:class:`~savo_gui.core.tissue.TissueError`, which also catches tissue problems found by
core) and show ``str(err)``: every message names the file (or the object) and says what is
wrong and what to do, so no traceback need ever reach a user.

    TissueError (ValueError)            core: the label volume cannot be tissue
    └── InputError                      io: an input file or value is unusable
        ├── ImageReadError              not an image, truncated, unreadable, wrong dimensions
        ├── GeometryError               shapes/affines disagree, no overlap, root outside
        └── SegmentationError           labels/probabilities/intensities cannot give tissue
            └── HemisphereError         no grey and white matter on the side kept

:class:`InputWarning` flags input that is usable but probably not what was meant (a root
deep inside tissue, a NIfTI header without orientation).
"""

from __future__ import annotations

from pathlib import Path

from savo_gui.core.tissue import TissueError

__all__ = [
    "InputError",
    "ImageReadError",
    "GeometryError",
    "SegmentationError",
    "HemisphereError",
    "InputWarning",
    "source_name",
]


class InputError(TissueError):
    """An input file or value cannot be used; ``str(err)`` names it and says why.

    Parameters
    ----------
    message : str
        What is wrong and what to do about it.
    source : str or path-like, optional
        The file (or object name) at fault; prefixed to the message as ``"<source>: "``.
    open_as : tuple of str
        Tissue kinds (``load_tissue``'s ``kind``: "labels", "probabilities", "t1") as which
        the file may open instead, for a front end to name in its own words (the desktop
        application: its File menu's items); the message says it in plain words.
    """

    def __init__(
        self, message: str, source: str | Path | None = None, *, open_as: tuple[str, ...] = ()
    ):
        self.source = None if source is None else str(source)
        self.reason = message
        self.open_as = tuple(open_as)
        super().__init__(message if source is None else f"{source}: {message}")


class ImageReadError(InputError):
    """The file is not a readable 3-D image (wrong format, truncated, 2-D/4-D, bad header)."""


class GeometryError(InputError):
    """Volumes disagree in shape or affine, do not overlap, or a point lies outside."""


class SegmentationError(InputError):
    """Labels, probabilities or intensities that cannot be turned into grey/white tissue."""


class HemisphereError(SegmentationError):
    """Keeping one hemisphere leaves no tissue (or one class): the midline is elsewhere.

    Front ends add how to give the midline in their own words (a flag, a dialog's choice)."""


class InputWarning(UserWarning):
    """Input that is usable but probably not what was meant."""


def source_name(obj) -> str:
    """The name to put in front of a message about ``obj`` (a path, a volume or a tissue)."""
    if isinstance(obj, str | Path):
        return str(obj)
    return str(getattr(obj, "name", obj))
