"""What a tab hands out as files: the run on show (CSV, JSON with its accuracy check), its case as
code (a Python script, a notebook), as a preset file and as a share link. Calls the core's writers; formats nothing.

A file downloads in one click (viser's ``save_immediately``: before, a button made a notification
with a link to click, over the 3D view) and is named after its case: robot, controller and a short
hash of the scenario (``tsmc_planar_rr_tsm_3f9a0c.csv``), so that the files of two cases never
share a name (they all were ``tsmc_planar_rr_tsm.*``).
"""
from __future__ import annotations

import hashlib
from typing import Any

from ...core import Scenario, to_csv, to_json, to_notebook, to_preset_json, to_script
from ..web.links import share_link


def download(runs: Any, client: Any, kind: str) -> None:
    """The run on show as CSV or JSON (what the panel shows: the same Result object, and in
    the JSON its accuracy check, as the table shows it: the ≈ values and the artefacts), or
    its case as a Python script (``py``) or a notebook (``ipynb``), sent to ``client``."""
    with runs.lock:  # the check and the predictions of this very result
        res, predicted, flags = runs.result, runs.predicted, runs.flags
        accurate = runs.accurate.metrics if runs.accurate is not None else None
    if res is None or not hasattr(client, "send_file_download"):
        return
    name = case_name(res.scenario)
    if kind == "csv":
        content = to_csv(res)
    elif kind == "py":
        content = to_script(res.scenario, name + ".py")
    elif kind == "ipynb":
        content = to_notebook(res.scenario, name + ".ipynb")
    else:
        kind, content = "json", to_json(res, predicted, accurate, flags)
    client.send_file_download(f"{name}.{kind}", content.encode(), save_immediately=True)


def save_preset(sc: Scenario | None, client: Any) -> None:
    """``sc`` as a preset file (JSON) sent to ``client``."""
    if sc is not None and hasattr(client, "send_file_download"):
        client.send_file_download(f"{case_name(sc, 'tsmc_preset')}.json", to_preset_json(sc).encode(), save_immediately=True)


def case_name(sc: Scenario, prefix: str = "tsmc") -> str:
    """A file name for ``sc``'s case: ``prefix``, robot, controller and the first 6 hex digits of
    the SHA-1 of its preset JSON (the same case, the same name)."""
    digest = hashlib.sha1(to_preset_json(sc).encode()).hexdigest()[:6]
    return f"{prefix}_{sc.robot}_{sc.controller}_{digest}"


def share_text(page: str, code: str) -> str:
    """What the Share button shows: a link to ``page`` (the tab's address) that opens preset
    ``code``, or why there is none (a link the server would answer 414: issue 35)."""
    try:
        link = share_link(page, code)
    except ValueError as exc:
        return f"No link: {exc}."
    return f"Open this case: [{link[:48]}…]({link})\n\nor paste the preset code below."
