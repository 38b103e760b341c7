#!/usr/bin/env python3
"""Checks a built mdbook (python3 standard library only).

Usage:  .ci/check_book.py [BOOK_DIR]        (default: book; reads BOOK_DIR/book.toml)

Checks, over every HTML page of the build output:
  - every local href/src target exists, and a #fragment names an id on the target page;
  - every <img> source exists and is non-empty (an .svg must also parse as XML);
  - the stylesheets' url(...) targets (KaTeX's fonts) exist;
  - no math is left unrendered: no `$$`, `\\(`, `\\[` or TeX command in the text outside code,
    no KaTeX error marker, and pages whose source has math contain KaTeX output;
  - no strikethrough (<del>, <s>): the book has none on purpose, and KaTeX's `\\tilde` accent is a
    literal `~` that the Markdown pass after the math pass turns into one (book/katex-macros.txt);
  - no `{{#include ...}}` text is left over and no code block is empty;
and, over the sources:
  - every {{#include FILE:ANCHOR}} names an existing file holding `ANCHOR: name` and
    `ANCHOR_END: name` (mdbook silently includes nothing for a missing anchor);
  - every non-draft chapter in SUMMARY.md was built;
  - every algorithm chapter (a page with a `## Key equations` section) has the template the
    introduction promises: Background, Key equations, Pseudocode, Code, Results, Exercises,
    Reproduce it, References (`## ` headings, in any order; "Reproduce it: ..." counts);
  - and it warns (without failing) about an anchored include of more than 60 lines.

Prints one summary line, or one line per failure and exits 1.
"""

import os
import re
import sys
try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11: read the two keys we need by hand
    tomllib = None
import xml.etree.ElementTree as ET
from html.parser import HTMLParser
from urllib.parse import unquote, urlsplit

# Elements whose text is code or machinery, not prose.
CODE_TAGS = {"pre", "code", "script", "style", "textarea", "kbd", "samp"}
VOID_TAGS = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta",
             "source", "track", "wbr"}
INCLUDE_RE = re.compile(r"(?<!\\)\{\{\s*#(include|rustdoc_include|playground)\s+([^}]*?)\s*\}\}")
LEFTOVER_RE = re.compile(r"\{\{\s*#(include|rustdoc_include|playground|title)\b")
TEX_IN_TEXT_RE = re.compile(r"\$\$|\\\(|\\\)|\\\[|\\\]|\\[A-Za-z]{2,}")
CSS_URL_RE = re.compile(r"url\(\s*['\"]?([^'\")]+)['\"]?\s*\)")
MD_LINK_RE = re.compile(r"\[([^\]]*)\]\(([^)]*)\)")


class Page(HTMLParser):
    """Collects what the checks need from one HTML page."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.ids = set()
        self.links = []  # (tag, attribute, url, line)
        self.images = []  # (src, line)
        self.prose = []  # (text, line) outside code
        self.code_blocks = []  # [language, text, line] of <pre><code>
        self.all_text = []
        self.katex_spans = 0
        self.katex_errors = 0
        self.strikes = []  # line of each <del>/<s>/<strike>
        self._stack = []
        self._code_depth = 0
        self._in_katex = 0
        self._pre_code = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        line = self.getpos()[0]
        for key in ("id", "name") if tag == "a" else ("id",):
            if a.get(key):
                self.ids.add(a[key])
        classes = (a.get("class") or "").split()
        if "katex" in classes:
            self.katex_spans += 1
        if "katex-error" in classes:
            self.katex_errors += 1
        if tag in ("a", "link", "area") and a.get("href") is not None:
            self.links.append((tag, "href", a["href"], line))
        if tag in ("img", "script", "source", "iframe", "embed", "audio", "video") and a.get("src"):
            self.links.append((tag, "src", a["src"], line))
        if tag == "img":
            self.images.append((a.get("src") or "", line))
        if tag in ("del", "s", "strike"):
            self.strikes.append(line)
        if tag in VOID_TAGS:
            return
        katex_here = any(c in ("katex", "katex-display") for c in classes)
        self._stack.append((tag, katex_here))
        if katex_here:
            self._in_katex += 1
        if tag in CODE_TAGS:
            self._code_depth += 1
        if tag == "code" and self._stack[:-1] and self._stack[-2][0] == "pre":
            lang = next((c[len("language-"):] for c in classes if c.startswith("language-")), "")
            self._pre_code = [lang, "", line]
            self.code_blocks.append(self._pre_code)

    def handle_endtag(self, tag):
        if tag in VOID_TAGS:
            return
        # Pop to the matching open tag (tolerates unclosed <p>, <li>, ...).
        for i in range(len(self._stack) - 1, -1, -1):
            if self._stack[i][0] == tag:
                for t, k in self._stack[i:]:
                    if t in CODE_TAGS:
                        self._code_depth -= 1
                    if k:
                        self._in_katex -= 1
                    if t == "code":
                        self._pre_code = None
                del self._stack[i:]
                break

    def handle_data(self, data):
        self.all_text.append(data)
        if self._pre_code is not None:
            self._pre_code[1] += data
        if self._code_depth == 0 and self._in_katex == 0:
            self.prose.append((data, self.getpos()[0]))


def load_config(book_dir):
    with open(os.path.join(book_dir, "book.toml"), "rb") as f:
        raw = f.read()
    if tomllib is not None:
        cfg = tomllib.loads(raw.decode("utf-8"))
    else:
        cfg, section = {}, None
        for line in raw.decode("utf-8").splitlines():
            line = line.split("#", 1)[0].strip()
            if line.startswith("["):
                section = cfg.setdefault(line.strip("[]").strip(), {})
            elif "=" in line and section is not None:
                k, v = (x.strip() for x in line.split("=", 1))
                section[k] = v.strip('"')
    src = os.path.join(book_dir, cfg.get("book", {}).get("src", "src"))
    build = os.path.join(book_dir, cfg.get("build", {}).get("build-dir", "book"))
    # With several renderers mdbook writes each into its own folder.
    if os.path.isdir(os.path.join(build, "html")) and not os.path.exists(os.path.join(build, "index.html")):
        build = os.path.join(build, "html")
    return src, build


def summary_chapters(src):
    """(title, path) of the chapters SUMMARY.md links to; path '' for a draft."""
    out = []
    with open(os.path.join(src, "SUMMARY.md"), encoding="utf-8") as f:
        for line in f:
            for title, target in MD_LINK_RE.findall(line):
                out.append((title, target.strip()))
    return out


def check_includes(src, failures):
    """Every include in the sources resolves; anchors exist. Returns the number checked."""
    n = 0
    for root, _, files in os.walk(src):
        for name in sorted(files):
            if not name.endswith(".md"):
                continue
            md = os.path.join(root, name)
            with open(md, encoding="utf-8") as f:
                text = f.read()
            for m in INCLUDE_RE.finditer(text):
                n += 1
                line = text.count("\n", 0, m.start()) + 1
                where = f"{os.path.relpath(md)}:{line}"
                arg = m.group(2).strip()
                path, _, sel = arg.partition(":")
                target = os.path.normpath(os.path.join(root, path))
                if not os.path.isfile(target):
                    failures.append(f"{where}: include target {path} does not exist")
                    continue
                if not sel or re.fullmatch(r"[\d:]*", sel):
                    continue  # the whole file, or a line range
                with open(target, encoding="utf-8", errors="replace") as f:
                    body = f.read()
                start = re.search(r"ANCHOR:\s*" + re.escape(sel) + r"(?![\w-])", body)
                end = re.search(r"ANCHOR_END:\s*" + re.escape(sel) + r"(?![\w-])", body)
                if not start:
                    failures.append(f"{where}: anchor '{sel}' not found in {path} (no 'ANCHOR: {sel}')")
                elif not end or end.start() < start.start():
                    failures.append(f"{where}: anchor '{sel}' in {path} has no 'ANCHOR_END: {sel}' after it")
                elif not body[start.end():end.start()].split("\n", 1)[-1].strip():
                    failures.append(f"{where}: anchor '{sel}' in {path} is empty")
    return n


TEMPLATE = ["Background", "Key equations", "Pseudocode", "Code", "Results", "Exercises",
            "Reproduce it", "References"]
LONG_INCLUDE = 60


def check_template(src, failures):
    """Algorithm chapters have every section of the template. Returns how many were checked."""
    n = 0
    for name in sorted(os.listdir(src)):
        if not name.endswith(".md"):
            continue
        with open(os.path.join(src, name), encoding="utf-8") as f:
            text = re.sub(r"```.*?```", "", f.read(), flags=re.S)
        heads = [h.strip() for h in re.findall(r"^## (.+)$", text, flags=re.M)]
        if "Key equations" not in heads:
            continue
        n += 1
        for section in TEMPLATE:
            if not any(h == section or h.startswith(section + ":") for h in heads):
                failures.append(f"{name}: no '## {section}' section (the chapter template)")
    return n


def long_includes(src):
    """(page, include, lines) of anchored includes longer than LONG_INCLUDE lines."""
    out = []
    for name in sorted(os.listdir(src)):
        if not name.endswith(".md"):
            continue
        with open(os.path.join(src, name), encoding="utf-8") as f:
            text = f.read()
        for m in INCLUDE_RE.finditer(text):
            path, _, sel = m.group(2).strip().partition(":")
            target = os.path.normpath(os.path.join(src, path))
            if not sel or re.fullmatch(r"[\d:]*", sel) or not os.path.isfile(target):
                continue
            with open(target, encoding="utf-8", errors="replace") as f:
                lines = f.read().split("\n")
            start = next((i for i, l in enumerate(lines)
                          if re.search(r"ANCHOR:\s*" + re.escape(sel) + r"(?![\w-])", l)), None)
            if start is None:
                continue
            body = []
            for l in lines[start + 1:]:
                if re.search(r"ANCHOR_END:\s*" + re.escape(sel) + r"(?![\w-])", l):
                    break
                if "ANCHOR" not in l:
                    body.append(l)
            if len(body) > LONG_INCLUDE:
                out.append((name, m.group(2).strip(), len(body)))
    return out


def source_has_math(md_path):
    """True when a chapter's markdown has $-delimited math outside code."""
    try:
        with open(md_path, encoding="utf-8") as f:
            text = f.read()
    except OSError:
        return False
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    text = re.sub(r"`[^`\n]*`", "", text)
    text = text.replace("\\$", "")
    return bool(re.search(r"\$[^$\s][^$]*\$", text))


def main():
    book_dir = sys.argv[1] if len(sys.argv) > 1 else "book"
    src, build = load_config(book_dir)
    failures = []
    if not os.path.isfile(os.path.join(build, "index.html")):
        print(f"book check: no build output at {build} (run `mdbook build {book_dir}` first)")
        return 1

    n_includes = check_includes(src, failures)
    n_template = check_template(src, failures)
    for page, inc, n in long_includes(src):
        print(f"book check: warning: {page}: include {inc} is {n} lines (more than {LONG_INCLUDE})")

    pages = {}
    for root, dirs, files in os.walk(build):
        dirs.sort()
        for name in sorted(files):
            if name.endswith(".html"):
                path = os.path.join(root, name)
                p = Page()
                with open(path, encoding="utf-8") as f:
                    p.feed(f.read())
                p.close()
                pages[os.path.normpath(path)] = p

    n_links = n_images = 0
    for path, page in pages.items():
        rel = os.path.relpath(path, build)
        # The 404 page is served from any depth and uses site-absolute URLs.
        if rel == "404.html":
            continue
        for tag, attr, url, line in page.links:
            parts = urlsplit(url)
            if parts.scheme or parts.netloc or url.startswith("//"):
                continue  # external
            n_links += 1
            where = f"{rel}:{line}: <{tag} {attr}=\"{url}\">"
            if parts.path:
                target = os.path.normpath(os.path.join(os.path.dirname(path), unquote(parts.path)))
                if not target.startswith(os.path.normpath(build)):
                    failures.append(f"{where} points outside the book")
                    continue
                if os.path.isdir(target):
                    target = os.path.join(target, "index.html")
                if not os.path.isfile(target):
                    failures.append(f"{where}: target does not exist")
                    continue
            else:
                target = path
            frag = unquote(parts.fragment)
            if frag and target.endswith(".html"):
                tpage = pages.get(os.path.normpath(target))
                if tpage is not None and frag not in tpage.ids:
                    failures.append(f"{where}: no id '{frag}' on {os.path.relpath(target, build)}")

        for src_url, line in page.images:
            n_images += 1
            where = f"{rel}:{line}: <img src=\"{src_url}\">"
            parts = urlsplit(src_url)
            if not src_url:
                failures.append(f"{where}: empty src")
                continue
            if parts.scheme or parts.netloc:
                failures.append(f"{where}: image is not shipped with the book")
                continue
            target = os.path.normpath(os.path.join(os.path.dirname(path), unquote(parts.path)))
            if not os.path.isfile(target):
                continue  # already reported as a broken link
            if os.path.getsize(target) == 0:
                failures.append(f"{where}: image file is empty")
            elif target.endswith(".svg"):
                try:
                    ET.parse(target)
                except ET.ParseError as e:
                    failures.append(f"{where}: SVG does not parse: {e}")

        # Unrendered math and leftovers, outside code.
        if rel != "print.html":  # print.html repeats every chapter; report each once
            for text, line in page.prose:
                m = TEX_IN_TEXT_RE.search(text)
                if m:
                    ctx = text[max(0, m.start() - 30):m.end() + 30].replace("\n", " ")
                    failures.append(f"{rel}:{line}: unrendered math '{m.group(0)}' in \"{ctx.strip()}\"")
            for line in page.strikes:
                failures.append(f"{rel}:{line}: strikethrough in the output (two KaTeX `~` accents?)")
            if page.katex_errors:
                failures.append(f"{rel}: {page.katex_errors} KaTeX error(s) (class katex-error)")
            full = "".join(page.all_text)
            m = LEFTOVER_RE.search(full)
            if m:
                failures.append(f"{rel}: leftover '{full[m.start():m.start() + 60].splitlines()[0]}' (include not expanded)")
            for lang, text, line in page.code_blocks:
                if not text.strip():
                    failures.append(f"{rel}:{line}: empty ```{lang} code block (an include that found nothing?)")

    # Stylesheets' url(...) targets: KaTeX's fonts must ship with the book.
    n_css_urls = 0
    for root, _, files in os.walk(build):
        for name in files:
            if not name.endswith(".css"):
                continue
            css = os.path.join(root, name)
            with open(css, encoding="utf-8", errors="replace") as f:
                text = f.read()
            for url in CSS_URL_RE.findall(text):
                parts = urlsplit(url)
                if parts.scheme or parts.netloc or url.startswith("#"):
                    continue
                n_css_urls += 1
                target = os.path.normpath(os.path.join(root, unquote(parts.path)))
                if not os.path.isfile(target):
                    failures.append(f"{os.path.relpath(css, build)}: url({url}) does not exist")

    # SUMMARY: every non-draft chapter was built; chapters with math show rendered math.
    n_chapters = 0
    for title, target in summary_chapters(src):
        if not target:
            continue  # a draft chapter
        n_chapters += 1
        html = os.path.normpath(os.path.join(build, re.sub(r"\.md$", ".html", target)))
        if html.endswith(os.sep + "README.html"):
            html = html[: -len("README.html")] + "index.html"
        page = pages.get(html)
        if page is None:
            failures.append(f"SUMMARY.md: chapter '{title}' ({target}) was not built")
            continue
        if source_has_math(os.path.join(src, target)) and page.katex_spans == 0:
            failures.append(f"{target}: has $-math in its source but no KaTeX output in {os.path.relpath(html, build)}")

    if failures:
        failures = list(dict.fromkeys(failures))  # a zoomable image appears twice on its page
        for f in failures:
            print(f"book check: FAIL {f}")
        print(f"book check: {len(failures)} failure(s)")
        return 1
    print(f"book check: {len(pages)} pages, {n_links} links, {n_images} images, "
          f"{n_includes} includes, {n_css_urls} stylesheet urls, {n_chapters} chapters "
          f"({n_template} in the full template) OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
