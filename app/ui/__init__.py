"""Viser UI of tsmc-lab: one place each for the panel, scene, plots, table, scheduler, session."""
