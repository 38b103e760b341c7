#!/usr/bin/env python3
"""Opens every page of the built book in headless Chromium and checks what a reader sees.

Usage:  .ci/browser_check.py BUILD_DIR SUMMARY_MD SCREEN_DIR [CHROMIUM]

Serves BUILD_DIR over a local http.server, drives Chromium through the DevTools protocol
(python3 standard library + the `websocket-client` package) and fails on, for every page:
  - a resource that failed to load (an image, a stylesheet, a font: network failure or HTTP >= 400),
    and an <img> that did not decode (naturalWidth 0);
  - an in-page anchor (href="#x", or a link to this page with #x) naming no element;
  - unrendered math in the rendered text outside code: a literal `$$`, `\\frac`, `\\tilde` or
    any other `\\command`;
  - a strikethrough (<del>, <s>, <strike> or text-decoration: line-through): the book never
    strikes text out on purpose, and two KaTeX `\\tilde` accents in one paragraph become one
    (the accent is a literal `~` that the Markdown pass after the math pass reads as `~...~`);
  - KaTeX output whose stylesheet did not apply (its font is not KaTeX_*);
  - a console error or an uncaught exception.
It saves a screenshot of the first screen of each chapter named in SUMMARY_MD as
SCREEN_DIR/<chapter>.png. Prints one summary line, or one line per failure and exits 1.
"""

import base64
import functools
import http.server
import json
import os
import re
import shutil
import socketserver
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from urllib.parse import unquote, urlsplit

import websocket  # websocket-client

WIDTH, HEIGHT = 1280, 900
LOAD_TIMEOUT_S = 30.0

# Runs in the page after load; returns what the checks need.
PAGE_PROBE = r"""
(() => {
  const out = {badImages: [], badAnchors: [], tex: [], strike: [], katex: 0, katexUnstyled: 0};
  for (const img of document.images) {
    if (!img.complete || img.naturalWidth === 0) out.badImages.push(img.getAttribute('src'));
  }
  const here = location.pathname;
  for (const a of document.querySelectorAll('a[href]')) {
    const raw = a.getAttribute('href');
    let u;
    try { u = new URL(raw, location.href); } catch (e) { out.badAnchors.push(raw); continue; }
    if (u.origin !== location.origin || u.pathname !== here || !u.hash) continue;
    const id = decodeURIComponent(u.hash.slice(1));
    if (!document.getElementById(id) && !document.getElementsByName(id).length) out.badAnchors.push(raw);
  }
  // Rendered text outside code, KaTeX, scripts and the sidebar's machinery.
  const skip = new Set(['PRE', 'CODE', 'SCRIPT', 'STYLE', 'TEXTAREA', 'KBD', 'SAMP']);
  const walker = document.createTreeWalker(document.querySelector('main') || document.body,
                                           NodeFilter.SHOW_TEXT);
  const texRe = /\$\$|\\(frac|tilde|[A-Za-z]{2,})/;
  for (let n = walker.nextNode(); n; n = walker.nextNode()) {
    let p = n.parentElement, inside = false;
    for (let e = p; e; e = e.parentElement) {
      if (skip.has(e.tagName) || e.classList.contains('katex')) { inside = true; break; }
    }
    if (inside) continue;
    const m = n.nodeValue.match(texRe);
    if (m) out.tex.push(n.nodeValue.slice(Math.max(0, m.index - 30), m.index + 40).trim());
  }
  for (const e of document.querySelectorAll('main del, main s, main strike')) {
    out.strike.push(e.textContent.slice(0, 60));
  }
  for (const e of document.querySelectorAll('main *')) {
    if (getComputedStyle(e).textDecorationLine.includes('line-through')) {
      out.strike.push(e.tagName + ': ' + e.textContent.slice(0, 60));
      break;
    }
  }
  for (const e of document.querySelectorAll('.katex')) {
    out.katex++;
    if (!/KaTeX_/.test(getComputedStyle(e.querySelector('.katex-html') || e).fontFamily)) {
      out.katexUnstyled++;
    }
  }
  return JSON.stringify(out);
})()
"""


class Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


def serve(root):
    handler = functools.partial(Quiet, directory=root)
    httpd = socketserver.ThreadingTCPServer(("127.0.0.1", 0), handler)
    httpd.daemon_threads = True
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    return httpd


class Cdp:
    """One DevTools page session: send commands, collect events."""

    def __init__(self, ws_url):
        self.ws = websocket.create_connection(ws_url, timeout=LOAD_TIMEOUT_S, suppress_origin=True)
        self.next_id = 0
        self.events = []

    def call(self, method, **params):
        self.next_id += 1
        my_id = self.next_id
        self.ws.send(json.dumps({"id": my_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == my_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            if "method" in msg:
                self.events.append(msg)

    def wait_for(self, method, timeout=LOAD_TIMEOUT_S):
        deadline = time.monotonic() + timeout
        for i, ev in enumerate(self.events):
            if ev["method"] == method:
                del self.events[: i + 1]
                return True
        while time.monotonic() < deadline:
            msg = json.loads(self.ws.recv())
            if "method" in msg:
                self.events.append(msg)
                if msg["method"] == method:
                    return True
        return False


def start_chromium(binary, profile):
    args = [binary, "--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run",
            "--no-default-browser-check", "--disable-extensions", "--hide-scrollbars",
            "--remote-debugging-port=0", f"--user-data-dir={profile}",
            f"--window-size={WIDTH},{HEIGHT}", "about:blank"]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    port_file = os.path.join(profile, "DevToolsActivePort")
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if os.path.exists(port_file):
            lines = open(port_file).read().split()
            if lines:
                return proc, int(lines[0])
        if proc.poll() is not None:
            break
        time.sleep(0.1)
    proc.kill()
    raise RuntimeError(f"{binary} did not open a DevTools port")


def chapters(summary_md):
    out = []
    with open(summary_md, encoding="utf-8") as f:
        for _, target in re.findall(r"\[([^\]]*)\]\(([^)]+)\)", f.read()):
            out.append(re.sub(r"\.md$", ".html", target.strip()))
    return out


def browser_favicon_request(ev):
    """Whether a DevTools event is about the site-root /favicon.ico Chromium requests on its own."""
    p = ev.get("params", {})
    url = (p.get("response") or {}).get("url") or (p.get("entry") or {}).get("url") or ""
    return urlsplit(url).path == "/favicon.ico"


def check_page(cdp, url, rel):
    """Loads one page; returns its failures and its number of formulas."""
    failures = []
    cdp.events.clear()
    cdp.call("Page.navigate", url=url)
    if not cdp.wait_for("Page.loadEventFired"):
        return [f"{rel}: did not load within {LOAD_TIMEOUT_S:.0f} s"], 0
    # Fonts load lazily once text uses them: wait for them before looking.
    cdp.call("Runtime.evaluate", expression="document.fonts.ready.then(() => 1)", awaitPromise=True)
    probe = json.loads(cdp.call("Runtime.evaluate", expression=PAGE_PROBE,
                                returnByValue=True)["result"]["value"])
    requests = {}
    for ev in cdp.events:
        m, p = ev["method"], ev.get("params", {})
        # A page without an icon link (toc.html) makes Chromium ask for /favicon.ico by itself,
        # sooner or later after the load: that request is the browser's, not the book's.
        if browser_favicon_request(ev):
            continue
        if m == "Network.requestWillBeSent":
            requests[p["requestId"]] = p["request"]["url"]
        elif m == "Network.responseReceived" and p["response"]["status"] >= 400:
            failures.append(f"{rel}: {p['response']['status']} for {p['response']['url']}")
        elif m == "Network.loadingFailed" and not p.get("canceled"):
            failures.append(f"{rel}: failed to load {requests.get(p['requestId'], '?')}: "
                            f"{p.get('errorText')}")
        elif m == "Runtime.exceptionThrown":
            d = p["exceptionDetails"]
            text = (d.get("exception") or {}).get("description") or d.get("text")
            failures.append(f"{rel}: uncaught exception: {text}")
        elif m == "Runtime.consoleAPICalled" and p["type"] in ("error", "assert"):
            args = " ".join(str(a.get("value", a.get("description", ""))) for a in p["args"])
            failures.append(f"{rel}: console.{p['type']}: {args}")
        elif m == "Log.entryAdded" and p["entry"]["level"] == "error":
            failures.append(f"{rel}: console error: {p['entry']['text']} {p['entry'].get('url', '')}")
    for src in probe["badImages"]:
        failures.append(f"{rel}: image did not load: {src}")
    for href in probe["badAnchors"]:
        failures.append(f"{rel}: in-page anchor names no element: {href}")
    for ctx in probe["tex"]:
        failures.append(f"{rel}: unrendered math in \"{ctx}\"")
    for ctx in probe["strike"]:
        failures.append(f"{rel}: strikethrough (a KaTeX '~' read as Markdown?): \"{ctx}\"")
    if probe["katexUnstyled"]:
        failures.append(f"{rel}: {probe['katexUnstyled']} of {probe['katex']} formulas without "
                        "KaTeX's stylesheet (font is not KaTeX_*)")
    return failures, probe["katex"]


def main():
    if len(sys.argv) < 4:
        print(__doc__)
        return 2
    build, summary, screens = sys.argv[1:4]
    binary = sys.argv[4] if len(sys.argv) > 4 else shutil.which("chromium") or "/usr/bin/chromium"
    pages = sorted(os.path.relpath(os.path.join(r, f), build)
                   for r, _, fs in os.walk(build) for f in fs if f.endswith(".html"))
    # The 404 page uses site-absolute URLs for a server that maps every miss to it.
    pages = [p for p in pages if p != "404.html"]
    shots = set(chapters(summary))
    os.makedirs(screens, exist_ok=True)

    httpd = serve(build)
    base = f"http://127.0.0.1:{httpd.server_address[1]}/"
    profile = tempfile.mkdtemp(prefix="rlbook-chromium-")
    proc = None
    failures, n_math, n_shots = [], 0, 0
    t0 = time.monotonic()
    try:
        proc, port = start_chromium(binary, profile)
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list") as r:
            targets = json.load(r)
        page_ws = next(t["webSocketDebuggerUrl"] for t in targets if t["type"] == "page")
        cdp = Cdp(page_ws)
        for domain in ("Page", "Runtime", "Log", "Network"):
            cdp.call(f"{domain}.enable")
        cdp.call("Network.setCacheDisabled", cacheDisabled=True)
        cdp.call("Emulation.setDeviceMetricsOverride", width=WIDTH, height=HEIGHT,
                 deviceScaleFactor=1, mobile=False)
        for rel in pages:
            fails, k = check_page(cdp, base + rel, rel)
            failures += fails
            n_math += k
            if rel in shots:
                png = cdp.call("Page.captureScreenshot", format="png")["data"]
                name = os.path.splitext(rel)[0].replace("/", "_") + ".png"
                with open(os.path.join(screens, name), "wb") as f:
                    f.write(base64.b64decode(png))
                n_shots += 1
        for rel in shots:
            if rel not in pages:
                failures.append(f"SUMMARY.md: {rel} was not built")
        cdp.ws.close()
    finally:
        if proc is not None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
        httpd.shutdown()
        shutil.rmtree(profile, ignore_errors=True)

    if failures:
        for f in dict.fromkeys(failures):
            print(f"browser check: FAIL {f}")
        print(f"browser check: {len(failures)} failure(s)")
        return 1
    print(f"browser check: {len(pages)} pages in {os.path.basename(binary)}, {n_math} formulas, "
          f"{n_shots} screenshots in {screens}, {time.monotonic() - t0:.1f} s, OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
