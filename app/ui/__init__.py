"""The viser front end of tsmc-lab, in layers; each imports only the layers below it and
``app.core``'s public names (tests/test_layers.py checks both):

* ``web/`` — the web tier's rules, no GUI: the request gate (Host, Origin, token, CSP), addresses
  and share links, log lines, upload caps;
* ``views/`` — what a tab draws: the stylesheet, number boxes, plots, tables, the results column,
  the 3D arm and its replay;
* ``jobs/`` — where a tab's work runs: the shared scheduler, the tab's runs (newest wins) and the
  long jobs (gain map, study, tuning) with their tabs;
* ``live/`` — live mode: the arm in real time, its handles, plots and the live budget;
* ``tab/`` — one browser tab: the session that composes the views, the controls, the edit path,
  the lessons, the layout, the files it hands out;
* ``server/`` — the process: the viser server and its tabs (``App``), the command line.
"""
