"""What a tab draws: the stylesheet and colours (:mod:`.style`), number boxes (:mod:`.boxes`),
uPlot plots (:mod:`.plots`), the metric row and tables (:mod:`.table`), the results column
(:mod:`.results`), the 3D arm (:mod:`.scene`) and its replay (:mod:`.playback`). Imports the web
tier's rules only."""
