"""Imported by the figure workers' fork server: matplotlib loaded and warmed up once.

The fork server of :class:`~ident.foundation.figures.FigureDrawer` imports it (its
``preload``): matplotlib imported and a small figure drawn once, so that every figure worker
forked from the server starts warm (fonts loaded, the caches filled: the first figure drawn in
a process took 0.3-0.6 s longer than the same drawn again, issue 15).

Importing this module draws that figure; nothing else imports it.
"""

from ident.foundation.figures import _warm_up

__all__: list[str] = []

_warm_up(150)
