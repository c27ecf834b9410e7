"""Live mode of a tab: the arm in real time (:mod:`.mode`: the switch, the loop, its inputs), its
handles in the 3D view (:mod:`.handles`), its plots and metric row (:mod:`.plots`) and the
server-wide budget of live arms (:mod:`.budget`). Imports the views below it, never the tab."""
