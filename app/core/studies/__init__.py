"""Questions over many runs: predictions (theory), compare mode and equal effort, gain maps (sweep),
Monte Carlo studies, the lessons and the notes."""
