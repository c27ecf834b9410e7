"""The process: the viser server and one session per browser tab (:mod:`.app`, ``App``) and the
command line ``python -m app`` (:mod:`.cli`). The top layer: imports every other."""
