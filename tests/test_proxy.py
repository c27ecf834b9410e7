"""The web tier scaled out for real (issue 37): two app processes behind nginx, configured by the
project's own deploy/nginx.conf (only the addresses swapped, as compose.yaml's would be), and
browserless pages that read what the server sends (tests/serving.py ``RawPage``).

Twenty tabs through the proxy each drag k1 joint 1 through five values: every tab settles on its
last value (its status says "running…" after the last value, then "ok", and the case its Share
link carries has that value), the tabs land on both processes, and a share link made through
the proxy names the proxy and opens the same case through it (on whichever process).

Debian's nginx runs it (``.ci/run`` installs it); without nginx the test fails, saying so.
"""
from __future__ import annotations

import dataclasses
import urllib.parse
import urllib.request

import pytest
from deadlines import DEADLINE
from serving import ROOT, Proxy, RawPage, established, free_port, nginx_config, share, start_app, wait_for

from app.core import decode, simulate
from app.ui.views.table import fmt

TOKEN = "proxy-test-token-0123"
TABS = 20


@pytest.mark.slow
def test_twenty_tabs_through_nginx_settle_land_on_both_processes_and_share_links_work(tmp_path):
    ports = [free_port(), free_port()]
    listen = free_port()
    apps, proxy, pages = [], None, []
    try:
        for port in ports:
            apps.append(start_app(["--token", TOKEN, "--trusted-proxy", "127.0.0.1", "--workers", "1"], port=port))
        proxy = Proxy(nginx_config(listen, ports, tmp_path), tmp_path)
        site = f"http://127.0.0.1:{listen}"
        wait_for(lambda: _get(f"{site}/healthz") == 200, what="the proxy to answer")
        assert _get(f"{site}/?token={TOKEN}") == 200 and _get(f"{site}/") == 403  # the token, through the proxy
        for _ in range(TABS):
            pages.append(RawPage(f"ws://127.0.0.1:{listen}/?token={TOKEN}"))
        for page in pages:
            wait_for(lambda: page.markdown("**Status:** ok") != "", timeout=DEADLINE, what="every tab's first run")
        counts = [established(app.proc.pid, port) for app, port in zip(apps, ports)]
        assert sum(counts) == TABS and min(counts) >= TABS // 4, counts  # least_conn: both processes serve
        base = [decode(share(page)[0]) for page in pages]  # the case each tab opened on
        last, marks = {}, {}
        for step in range(5):
            for i, page in enumerate(pages):
                value = round(2.0 + 0.5 * step + 0.01 * i, 2)
                if step == 4:
                    marks[i] = len(page.history)
                page.set("k1 joint 1", value)
                last[i] = value
        links = {}
        for i, page in enumerate(pages):
            want = dataclasses.replace(base[i], k1=(last[i],) + tuple(base[i].k1[1:]))
            row = f"<td>joint 1</td><td>{fmt(simulate(want).metrics[0]['iae'])}"  # its IAE, as the metric row says it

            def settled(page=page, i=i, row=row) -> bool:  # a status after the last change, "ok", and the run's IAE
                after = page.history[marks[i]:]
                return bool(after) and after[-1].startswith("**Status:** ok") and page.contains(row)
            wait_for(settled, timeout=DEADLINE, what=f"tab {i} to settle on its last change (k1 = {last[i]})")
            code, links[i] = share(page)
            assert decode(code) == want, i  # the case in force is the last change, nothing else
        # a share link made through the proxy names the proxy, and opens the case through it
        link = links[0]
        assert link.startswith(f"http://127.0.0.1:{listen}/?token={TOKEN}&websocket=ws://127.0.0.1:{listen}/preset/"), link
        ws = urllib.parse.parse_qs(urllib.parse.urlsplit(link).query)["websocket"][0]
        opened = RawPage(ws)
        pages.append(opened)
        wait_for(lambda: opened.contains("Opened from a link"), what="the link's case")
        wait_for(lambda: opened.by_label("k1 joint 1")[1]["value"] == last[0], what="the link's k1")
    finally:
        for page in pages:
            try:
                page.close()
            except Exception:  # noqa: BLE001 (a tab that failed to open)
                pass
        if proxy is not None:
            proxy.stop()
        codes = [app.stop() for app in apps]  # (also when the proxy or a second app failed to start)
    assert codes == [0, 0] and all("Traceback" not in app.stderr for app in apps), [app.stderr[-2000:] for app in apps]


def _get(url: str) -> int:
    try:
        return urllib.request.urlopen(url, timeout=5).status
    except urllib.error.HTTPError as exc:
        return exc.code
    except OSError:
        return 0


def test_the_compose_proxy_serves_the_apps_from_the_projects_nginx_conf():
    """compose.yaml: nginx's official image on the project's configuration publishes the one
    port; the app replicas trust its fixed address and publish none."""
    import yaml

    compose = yaml.safe_load((ROOT / "compose.yaml").read_text())
    proxy, app = compose["services"]["proxy"], compose["services"]["app"]
    assert proxy["image"].startswith("nginx:") and proxy["ports"] == ["8080:8080"]
    assert any(v.startswith("./deploy/nginx.conf:") for v in proxy["volumes"])
    assert proxy["command"][-2:] == ["-g", "daemon off;"]  # in the foreground: the container's process
    fixed = proxy["networks"]["default"]["ipv4_address"]
    assert app["command"][app["command"].index("--trusted-proxy") + 1] == fixed
    assert "ports" not in app and app["deploy"]["replicas"] >= 2
    ipam = compose["networks"]["default"]["ipam"]["config"][0]
    import ipaddress

    # the fixed address is in the subnet and outside the range Docker hands out to the others
    assert ipaddress.ip_address(fixed) in ipaddress.ip_network(ipam["subnet"])
    assert ipaddress.ip_address(fixed) not in ipaddress.ip_network(ipam["ip_range"])
    # every replica is given the same two secrets, and compose refuses to start without them
    assert all(":?" in app["environment"][name] for name in ("TSMC_LAB_TOKEN", "TSMC_LAB_TEACHER_TOKEN"))
