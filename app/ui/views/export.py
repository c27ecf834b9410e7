"""Figures for slides and handouts: the plots on show saved as one PNG or one SVG file, each plot
under its title (issue 34: only the 3D canvas could be saved).

The page draws the plots (uPlot on a canvas each, its title and legend in HTML), so the page makes
the file: :data:`EXPORT_SCRIPT` takes the charts of viser's own chart registry
(``window.__viserTestpoints.uplots``) that are on show in the results column, in the column's order,
the ones whose titles start with one of ``data-titles`` ("" = every plot), and

* **PNG**: each chart's canvas (its curves, axes and ticks, as drawn) under its title, on one white
  canvas at the page's pixel ratio;
* **SVG**: for each chart its frame, its y and x ticks with their labels (uPlot's own splits), the
  axis labels, and a polyline per series on show, in the series' colour and dash (a marker's gaps
  split its line), in the chart's own pixel coordinates — vectors a slide tool opens and scales,

then hands the file to the browser as a download named ``data-name``. It runs as an inline event
handler (:func:`app.ui.views.boxes.run_in_page`), under the page's Content-Security-Policy.
"""
from __future__ import annotations

import json

from .boxes import run_in_page

EXPORT_SCRIPT = r"""
(function (img) {
  const titles = JSON.parse(img.dataset.titles), kind = img.dataset.kind, name = img.dataset.name;
  const all = Object.values((window.__viserTestpoints || {}).uplots || {}).map((x) => x.chart);
  const charts = all.filter((c) => {
    if (!c.root.offsetParent || !c.root.closest('[data-dock-region="right"]')) return false;
    const t = (c.root.querySelector(".u-title") || {}).textContent || "";
    return titles.length === 0 || titles.some((x) => t.replace(/^\u25b6 /, "").startsWith(x));
  });
  /* the column's order: column by column (a chart more than 60 px right of a column's first is
     the next column's), top to bottom in each */
  const box = (c) => c.root.getBoundingClientRect();
  const lefts = charts.map((c) => box(c).left).sort((a, b) => a - b);
  const starts = lefts.filter((x, i) => i === 0 || x - lefts[i - 1] > 60);
  const column = (c) => starts.filter((s) => box(c).left >= s - 60).length;
  charts.sort((a, b) => column(a) - column(b) || box(a).top - box(b).top);
  if (!charts.length) return;
  const title = (c) => ((c.root.querySelector(".u-title") || {}).textContent || "").replace(/^\u25b6 /, "");
  /* each series on show with a name: its label, colour and dash, for the legend under the title */
  const styled = (c, k) => {
    const s = c.series[k], given = typeof s.stroke === "function" ? s.stroke(c, k) : s.stroke;
    return { label: String(s.label || ""), stroke: typeof s._stroke === "string" ? s._stroke : (typeof given === "string" ? given : "#333"),
             dash: Array.isArray(s.dash) ? s.dash : [], width: s.width || 1 };
  };
  const legend = (c) => {
    const items = c.series.map((s, k) => k > 0 && s.show !== false && s.label ? styled(c, k) : null).filter(Boolean);
    /* a pair "x +" / "x −" drawn alike is one entry "x ±" */
    const same = (a, b) => a.stroke === b.stroke && a.dash.join() === b.dash.join();
    return items.filter((it) => !(/ −$/.test(it.label) && items.some((o) => o.label === it.label.slice(0, -1) + "+" && same(o, it))))
      .map((it) => / \+$/.test(it.label) && items.some((o) => o.label === it.label.slice(0, -1) + "−" && same(o, it))
        ? Object.assign({}, it, { label: it.label.slice(0, -1) + "±" }) : it);
  };
  /* the legend's entries in rows no wider than ``width``: [[item index, x from the row's left]…] per row */
  const rows = (widths, width) => {
    const out = [[]];
    let x = 0;
    widths.forEach((w, i) => {
      if (x > 0 && x + w > width) { out.push([]); x = 0; }
      out[out.length - 1].push([i, x]);
      x += w;
    });
    return out.filter((r) => r.length);
  };
  const rowsWidth = (row, widths) => row.length ? row[row.length - 1][1] + widths[row[row.length - 1][0]] : 0;
  const save = (blob, file) => {
    const a = document.createElement("a");
    a.href = window.URL.createObjectURL(blob);  /* (an inline handler sees document.URL as URL) */
    a.download = file;
    document.body.appendChild(a);
    a.click();
    setTimeout(() => { window.URL.revokeObjectURL(a.href); a.remove(); }, 5000);
  };
  const title_h = 24, line_h = 16, gap = 12, pad = 8, swatch = 18;  /* a chart's head: its title, then its legend's rows */
  if (kind === "png") {
    const r = devicePixelRatio || 1;
    const w = Math.max(...charts.map((c) => c.ctx.canvas.width)) + 2 * pad * r;
    const g = document.createElement("canvas").getContext("2d");
    g.font = (11 * r) + "px sans-serif";
    const laid = charts.map((c) => {
      const items = legend(c), widths = items.map((it) => (swatch + 4) * r + g.measureText(it.label).width + 12 * r);
      return { c, items, widths, rows: rows(widths, w - 2 * pad * r) };
    });
    const h = laid.reduce((s, l) => s + l.c.ctx.canvas.height + (title_h + line_h * l.rows.length + gap) * r, pad * r);
    const out = document.createElement("canvas");
    out.width = w; out.height = h;
    const o = out.getContext("2d");
    o.fillStyle = "#fff"; o.fillRect(0, 0, w, h);
    let y = pad * r;
    for (const { c, items, widths, rows: lines } of laid) {
      o.fillStyle = "#222"; o.font = (14 * r) + "px sans-serif"; o.textAlign = "center";
      o.fillText(title(c), w / 2, y + 16 * r);
      o.font = (11 * r) + "px sans-serif"; o.textAlign = "left";
      lines.forEach((row, n) => {
        const left = (w - rowsWidth(row, widths)) / 2, ly = y + (title_h + line_h * n) * r;
        for (const [i, x] of row) {
          const it = items[i];
          o.strokeStyle = it.stroke; o.lineWidth = Math.max(1, it.width) * r; o.setLineDash(it.dash.map((d) => d * r));
          o.beginPath(); o.moveTo(left + x, ly + 6 * r); o.lineTo(left + x + swatch * r, ly + 6 * r); o.stroke(); o.setLineDash([]);
          o.fillStyle = "#222"; o.fillText(it.label, left + x + (swatch + 4) * r, ly + 10 * r);
        }
      });
      const top = y + (title_h + line_h * lines.length) * r;
      o.drawImage(c.ctx.canvas, pad * r, top);
      y = top + c.ctx.canvas.height + gap * r;
    }
    out.toBlob((blob) => save(blob, name + ".png"), "image/png");
    return;
  }
  const esc = (s) => String(s).replace(/&/g, "&amp;").replace(/</g, "&lt;").replace(/>/g, "&gt;").replace(/"/g, "&quot;");
  const num = (x) => Number.isFinite(x) ? +x.toFixed(1) : 0;
  const parts = [];
  let y = pad, width = 0, n = 0;
  for (const c of charts) {
    const clip = "tsmc-clip-" + (n++);
    const bb = c.bbox, r = devicePixelRatio || 1;
    const L = bb.left / r, T = bb.top / r, W = bb.width / r, H = bb.height / r;
    const cw = c.width, ch = c.height;
    width = Math.max(width, cw + 2 * pad);
    const g = [`<g transform="translate(${pad},${y})">`, `<text x="${num(cw / 2)}" y="16" text-anchor="middle" font-size="14">${esc(title(c))}</text>`];
    const items = legend(c), widths = items.map((it) => swatch + 4 + 6.2 * it.label.length + 12);  /* ≈ 6.2 px a character at 11 px */
    const lines = rows(widths, cw);
    lines.forEach((row, n) => {
      const left = (cw - rowsWidth(row, widths)) / 2, ly = title_h + line_h * n;
      for (const [i, x] of row) {
        const it = items[i], dash = it.dash.length ? ` stroke-dasharray="${it.dash.join(" ")}"` : "";
        g.push(`<line class="legend" x1="${num(left + x)}" y1="${ly + 6}" x2="${num(left + x + swatch)}" y2="${ly + 6}" stroke="${esc(it.stroke)}" stroke-width="${it.width}"${dash}/>`,
               `<text class="legend" x="${num(left + x + swatch + 4)}" y="${ly + 10}" font-size="11">${esc(it.label)}</text>`);
      }
    });
    const head = title_h + line_h * lines.length;
    const oy = head;
    g.push(`<rect x="${num(L)}" y="${num(oy + T)}" width="${num(W)}" height="${num(H)}" fill="none" stroke="#ccc"/>`,
           `<clipPath id="${clip}"><rect x="${num(L)}" y="${num(oy + T)}" width="${num(W)}" height="${num(H)}"/></clipPath>`);
    c.axes.forEach((ax, k) => {
      const splits = ax._splits || [], scale = ax.scale || (k === 0 ? "x" : "y");
      if (ax.show === false) return;
      for (const v of splits) {
        if (k === 0) {
          const px = c.valToPos(v, scale);
          g.push(`<line x1="${num(L + px)}" y1="${num(oy + T + H)}" x2="${num(L + px)}" y2="${num(oy + T + H + 5)}" stroke="#555"/>`,
                 `<text x="${num(L + px)}" y="${num(oy + T + H + 17)}" text-anchor="middle" font-size="11">${esc(+(+v).toPrecision(6))}</text>`);
        } else {
          const py = c.valToPos(v, scale), right = ax.side === 1;
          const x0 = right ? L + W : L, x1 = right ? L + W + 5 : L - 5;
          g.push(`<line x1="${num(x0)}" y1="${num(oy + T + py)}" x2="${num(x1)}" y2="${num(oy + T + py)}" stroke="#555"/>`,
                 `<text x="${num(right ? x1 + 3 : x1 - 3)}" y="${num(oy + T + py + 4)}" text-anchor="${right ? "start" : "end"}" font-size="11">${esc(+(+v).toPrecision(6))}</text>`);
        }
      }
      if (ax.label) {
        if (k === 0) g.push(`<text x="${num(L + W / 2)}" y="${num(oy + T + H + 32)}" text-anchor="middle" font-size="12">${esc(ax.label)}</text>`);
        else {
          const x = ax.side === 1 ? L + W + 48 : L - 44, cy = oy + T + H / 2;
          g.push(`<text x="${num(x)}" y="${num(cy)}" transform="rotate(-90 ${num(x)} ${num(cy)})" text-anchor="middle" font-size="12">${esc(ax.label)}</text>`);
        }
      }
    });
    c.series.forEach((s, k) => {
      if (k === 0 || s.show === false) return;
      const xs = c.data[0], ys = c.data[k], scale = s.scale || "y";
      let run = [];
      const flush = () => {
        if (run.length > 1) {
          const st = styled(c, k), dash = st.dash.length ? ` stroke-dasharray="${st.dash.join(" ")}"` : "";
          g.push(`<polyline clip-path="url(#${clip})" fill="none" stroke="${esc(st.stroke)}" stroke-width="${st.width}"${dash} points="${run.join(" ")}"/>`);
        }
        run = [];
      };
      for (let i = 0; i < xs.length; i++) {
        const v = ys[i];
        if (v === null || !Number.isFinite(v)) { flush(); continue; }
        const px = c.valToPos(xs[i], "x"), py = c.valToPos(v, scale);
        if (!Number.isFinite(px) || !Number.isFinite(py)) { flush(); continue; }
        run.push(num(L + px) + "," + num(oy + T + py));
      }
      flush();
    });
    g.push("</g>");
    parts.push(g.join(""));
    y += head + ch + gap;
  }
  const svg = `<?xml version="1.0" encoding="UTF-8"?>\n<svg xmlns="http://www.w3.org/2000/svg" width="${num(width)}" height="${num(y)}" viewBox="0 0 ${num(width)} ${num(y)}" font-family="sans-serif"><rect width="100%" height="100%" fill="#fff"/>${parts.join("")}</svg>`;
  save(new Blob([svg], { type: "image/svg+xml" }), name + ".svg");
})(this);
"""
FIGURES = {"every plot on show": [], "e": ["Tracking error"], "σ": ["Sliding variable"], "τ": ["Torque"],
           "q": ["Joint angle"], "phase portraits": ["Phase portrait"]}  # menu entry -> title prefixes


def export_html(figure: str, kind: str, name: str, nonce: int) -> str:
    """The element that saves the plots of ``figure`` (a key of :data:`FIGURES`) as ``kind``
    ("png" or "svg") in a file named ``name`` + its suffix; ``nonce``: new content each time."""
    if kind not in ("png", "svg"):
        raise ValueError(f"figure: PNG or SVG, got {kind!r}")
    return run_in_page(EXPORT_SCRIPT, n=str(nonce), kind=kind, name=name, titles=json.dumps(FIGURES[figure]))
