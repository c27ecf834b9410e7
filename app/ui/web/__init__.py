"""The web tier's rules, without GUI state: the gate in front of every request (:mod:`.guard`),
addresses and share links (:mod:`.links`), the address to bind (:mod:`.bind`), library log
records as one line (:mod:`.logs`) and the caps on uploads (:mod:`.uploads`). Imports nothing of
the UI."""
