"""The tree model: the one description of a vascular tree every layer above shares.

The bottom layer (it imports only numpy and the standard library): :mod:`savo_gui.model.tree`
holds :class:`~savo_gui.model.tree.VascularTree` (points, parents, compartment radii and
flows in mm and ml/min), its :class:`~savo_gui.model.tree.Segments` and the tree's own
operations. The engine (``core``) hands its trees out in this form, ``io`` reads and writes
it (tree.csv, SWC, VTP, POV-Ray) and ``analysis`` measures it.
"""
