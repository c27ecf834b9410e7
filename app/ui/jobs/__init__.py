"""Where a tab's work runs: the shared worker pool with its fair queue (:mod:`.scheduler`), a
tab's runs, newest wins (:mod:`.runs`), and the long jobs with their tabs — gain map
(:mod:`.gainmap`), robustness study (:mod:`.robustness`), tuning (:mod:`.tuning`), their common
view (:mod:`.background`) and their owner per tab (:mod:`.longjobs`). Imports the views."""
