"""Reproducing the paper: episode traces, videos, plots, tables and the results page.

:mod:`~.trace` records what one episode looked like (every vehicle's pose and A_ROW box per
step, the agents' speed / acceleration / THW series, the violation events);
:mod:`~.video` turns an episode into MP4 (GIF without ffmpeg) with the A_ROW overlay and a HUD;
:mod:`~.plots` draws the tables, distributions, training curves and a bird's-eye view of an
episode; :mod:`~.tables` and :mod:`~.paper` put socialrow's numbers next to the paper's;
:mod:`~.html` writes the self-contained ``report.html``; :mod:`~.reproduce` runs it all
(``socialrow reproduce``).
"""
