"""mkdocs hooks (mkdocs.yml ``hooks``) that let the site use the repository's files
as they are laid out on disk:

* ``docs/changelog.md`` is a stand-in: its page is the repository's CHANGELOG.md,
  with CHANGELOG's links into ``docs/`` made relative to the site;
* the guides link ``../CHANGELOG.md``, which on the site is ``changelog.md``.

Both happen before mkdocs checks every link (``strict``)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent


def on_page_markdown(markdown, page, config, files):
    if page.file.src_uri == "changelog.md":
        text = (ROOT / "CHANGELOG.md").read_text()
        return re.sub(r"\]\(docs/", "](", text)
    depth = page.file.src_uri.count("/")
    up = "../" * (depth + 1)  # from the page's folder to the repository root
    target = "../" * depth + "changelog.md"
    return re.sub(rf"\]\({re.escape(up)}CHANGELOG\.md(#[^)]*)?\)",
                  lambda m: f"]({target}{m.group(1) or ''})", markdown)


_ROLE = re.compile(r":(?:class|func|meth|mod|attr|data|exc|obj):<code>(~?)([\w.]+)</code>")


def on_page_content(html, page, config, files):
    """The docstrings' reST roles (``:class:`~reload.sim.SimParams```) arrive as
    ``:class:<code>...</code>``: make them code, linked where the name is documented
    (mkdocs-autorefs resolves ``<autoref>``; ``optional`` keeps unknown names quiet)."""

    def link(m: re.Match) -> str:
        tilde, name = m.groups()
        shown = name.rsplit(".", 1)[-1] if tilde else name
        return f'<autoref optional identifier="{name}"><code>{shown}</code></autoref>'

    return _ROLE.sub(link, html)
