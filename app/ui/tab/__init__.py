"""One browser tab: the session that composes the views and wires them (:mod:`.session`), the
left column's controls (:mod:`.controls`), what a control's change does (:mod:`.edits`, with
:mod:`.coalesce`), the lesson navigator (:mod:`.lessons`) and spotlight (:mod:`.spotlight`), the
results layout (:mod:`.layout`) and the files a tab hands out (:mod:`.files`). Imports live
mode, the jobs and the views."""
