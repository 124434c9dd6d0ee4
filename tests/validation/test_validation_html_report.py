"""The HTML report a test engineer reads, built from synthetic measured runs (conex_jsb.validation.synthetic:
the project's simulator with a hidden change and coloured sensor noise) through the real validation, and read
back by parsing the HTML: the verdict first, a figure per channel (decoded: a valid PNG of nonzero size), the
frequency responses (or, without an input, the spectra), the ranked candidates with their costs, the fitted
effect's interval, the channels with no data named, and never 'nan'."""

from __future__ import annotations

import base64
import re
import struct
from html.parser import HTMLParser

import numpy as np
import pytest

from synth import RECORDED, make_run
from conex_jsb.sim.inputs import HookInput
from conex_jsb.validation.report import validate, write_html, write_json

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


class Doc(HTMLParser):
    """The body's elements in order: (tag, attrs, text inside it), and the images inside each id'd div."""

    def __init__(self):
        super().__init__()
        self.elements: list[list] = []
        self.open: list[list] = []
        self.images: dict[str, list[bytes]] = {}
        self.div_ids: list[str | None] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            src = a.get("src", "")
            assert src.startswith("data:image/png;base64,"), src[:40]
            data = base64.b64decode(src.split(",", 1)[1], validate=True)
            key = next((d for d in reversed(self.div_ids) if d), None)
            self.images.setdefault(key, []).append(data)
            return
        if tag == "div":
            self.div_ids.append(a.get("id"))
        table = next((id(e) for e in reversed(self.open) if e[0] == "table"), None)
        el = [tag, a, "", table]
        self.elements.append(el)
        self.open.append(el)

    def handle_endtag(self, tag):
        if tag == "div" and self.div_ids:
            self.div_ids.pop()
        for i in range(len(self.open) - 1, -1, -1):
            if self.open[i][0] == tag:
                del self.open[i:]
                break

    def handle_data(self, data):
        for el in self.open:
            el[2] += data

    def rows(self, table) -> list[str]:
        """The text of each row of ``table`` (an element), header first."""
        return [el[2] for el in self.elements if el[0] == "tr" and el[3] == id(table)]


def png_size(data: bytes) -> tuple[int, int]:
    """(width, height) from a PNG's IHDR; asserts the signature and the header chunk."""
    assert data[:8] == PNG_SIGNATURE, data[:8]
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13
    return struct.unpack(">II", data[16:24])


def _parse(path):
    html = path.read_text(encoding="utf-8")
    doc = Doc()
    doc.feed(html)
    return html, doc


def _tables_after(doc, heading: str):
    """The <table> elements following the heading whose text starts with ``heading``, up to the next heading of
    the same level."""
    level = None
    out = []
    for el in doc.elements:
        tag, text = el[0], el[2]
        if level is None:
            if tag in ("h2", "h3") and text.strip().startswith(heading):
                level = tag
            continue
        if tag == level or (level == "h3" and tag == "h2"):
            break
        if tag == "table":
            out.append(el)
    return out


def _check_no_nan(html: str):
    text = re.sub(r"src='data:[^']*'", "", html)
    hits = [m.start() for m in re.finditer(r"\bnan\b", text, re.IGNORECASE)]
    assert not hits, f"'nan' in the report: ...{text[max(hits[0] - 80, 0):hits[0] + 40]}..." if hits else ""


def test_report_of_a_run_with_a_hidden_effect(tmp_path):
    """The rear hook 0.8 ft higher than declared, under a hook sweep; a short library keeps the test quick (the
    report does not depend on the library's size)."""
    syn = make_run(tmp_path / "hook.csv", truth={"rig.rear_hook_raise_in": 26.0 + 0.8 * 12}, duration_s=20.0)
    rep, run, att = validate(syn, effects=["rear_hook_height", "cg_offset", "hook_separation", "sensor_delay"])
    html, doc = _parse(write_html(rep, run, att, tmp_path / "report.html"))
    # the verdict is the first paragraph, before any section, and it is the report's verdict
    first_p = next(i for i, el in enumerate(doc.elements) if el[0] == "p")
    first_h2 = next(i for i, el in enumerate(doc.elements) if el[0] == "h2")
    assert first_p < first_h2 and doc.elements[first_p][1].get("id") == "verdict", doc.elements[:4]
    assert rep["verdict"] in doc.elements[first_p][2], (doc.elements[first_p][2], rep["verdict"])
    assert rep["verdict"].startswith("missing effect(s) found: rear_hook_height"), rep["verdict"]
    # one figure per channel (time histories and residual), one frequency response per channel with a curve
    assert rep["channels"], rep["channels"]
    for k in rep["channels"]:
        imgs = doc.images.get(f"channel-{k}")
        assert imgs and len(imgs) == 1, (k, sorted(doc.images))
        w, h = png_size(imgs[0])
        assert w >= 600 and h >= 200 and len(imgs[0]) > 5000, (k, w, h, len(imgs[0]))
    frf = [k for k in rep["channels"] if f"frf-{k}" in doc.images]
    assert frf == list(att.frequency_curves["final"]) and len(frf) >= len(rep["channels"]) - 2, frf
    for k in frf:
        w, h = png_size(doc.images[f"frf-{k}"][0])
        assert w > 200 and h > 200, (k, w, h)
    # the ranked candidates of the first step with their costs, in rank order, as in the JSON
    cand = _tables_after(doc, "Step 1")[0]
    head, *rows = doc.rows(cand)
    for col in ("AIC", "T (dof)", "p", "weighted cost cut", "decision"):
        assert col in head, head
    ranked = rep["steps"][0]["candidates"]
    assert len(rows) == len(ranked) >= 4, (len(rows), len(ranked))
    for c, row in zip(ranked, rows):
        assert c["name"] in row and f"{c['aic']:.1f}" in row, (c["name"], c["aic"], row)
        assert f"{100 * c['weighted_cost_reduction']:.1f} %" in row, row
    # the fitted effect with its 95 % interval
    (eff,) = rep["effects_added"]
    ((par, d),) = eff["parameters"].items()
    table = _tables_after(doc, "Effects added")[0][2]
    lo, hi = d["ci95"]
    assert par in table and f"[{lo:.5g}, {hi:.5g}]" in table and f"{d['value']:.5g}" in table, table
    # its joint covariance, for what carries the fit's uncertainty on (a clearance)
    assert rep["covariance"]["effects"] == [eff["name"]] and rep["covariance"]["parameters"] == [par]
    assert rep["covariance"]["matrix"] == [[pytest.approx(d["std"] ** 2, rel=1e-12)]]
    # the report as written carries into a clearance: the fitted effect drawn from its 1-sigma, applied by each run
    from conex_jsb.clearance.spec import load_clearance
    from conex_jsb.validation.synthetic import BASELINE
    write_json(rep, tmp_path / "report.json")
    spec = tmp_path / "clearance.toml"
    spec.write_text('[clearance]\nairspeeds_kt = [40]\nreport = "report.json"\nsamples_min = 64\nsamples_max = 64\n'
                    '[base]\n' + "".join(f'"{k}" = "{v}"\n' for k, v in BASELINE.items()) +
                    '[criteria.lco_amplitude_deg]\nlimit = 2\nunit = "deg"\nprovenance = "estimate: the test\'s limit"\n')
    cl = load_clearance(spec)
    (q,) = cl.uncertain
    assert q.key == f"{eff['name']}.{par}" and (q.dist["mean"], q.dist["std"]) == (d["value"], d["std"])
    x = cl.samples[:, 0].astype(float)
    assert abs(x.mean() - d["value"]) < 0.1 * d["std"] and abs(x.std() / d["std"] - 1) < 0.1
    case = cl.study.cases()[int(np.argmax(x))]
    assert cl.study.case_config(case).rig.rear_hook_raise_in != run.cfg.rig.rear_hook_raise_in
    assert "fitted effects with their 95 % intervals" in html
    # the residual lines, sized; the channels the run does not record named as without data
    assert "Residual lines, sized" in html and "share of channel" in html
    run_items = " ".join(el[2] for el in doc.elements if el[0] == "li")
    assert "channels with no data (not recorded, not compared): T1_lb, T2_lb, T3_lb, T4_lb" in run_items, run_items
    _check_no_nan(html)
    size = len(html.encode("utf-8"))
    print(f"\nreport: {size / 1e6:.2f} MB, {sum(len(v) for v in doc.images.values())} figures")
    assert size < 3e6, size


def test_report_without_an_input_shows_spectra_and_names_missing_channels(tmp_path):
    """No hook command or position recorded (the hook held still) and no yaw-rate channel: the report says
    there is no frequency response, shows the spectra of measured and model instead, and names r_dps as
    without data. A 10 s record is too short for the residual-line test: the table says n/a, never nan."""
    recorded = tuple(q for q in RECORDED if q not in ("y_cmd", "y_hook_fwd", "r"))
    syn = make_run(tmp_path / "still.csv", duration_s=10.0, hook=HookInput(kind="none"), recorded=recorded, seed=4)
    rep, run, att = validate(syn, effects=["rear_hook_height", "sensor_delay"])
    html, doc = _parse(write_html(rep, run, att, tmp_path / "report.html"))
    assert "r_dps" not in rep["channels"]
    text = " ".join(el[2] for el in doc.elements if el[0] in ("p", "li"))
    assert "No frequency response: the run has no input (no hook position or command column)" in text, text
    assert re.search(r"No data \(not recorded\): [^.]*\br_dps\b", text), text
    for k in rep["channels"]:
        for key in (f"channel-{k}", f"spectrum-{k}"):
            imgs = doc.images.get(key)
            assert imgs, (key, sorted(doc.images))
            w, h = png_size(imgs[0])
            assert w > 200 and h > 200, (key, w, h)
    assert not any(k.startswith("frf-") for k in doc.images if k)
    _check_no_nan(html)


@pytest.mark.parametrize("value, shown", [(float("nan"), "n/a"), (None, "n/a"), (float("inf"), "n/a"), (0.25, "0.25")])
def test_numbers_never_print_nan(value, shown):
    from conex_jsb.validation.report import _f
    assert _f(value) == shown
