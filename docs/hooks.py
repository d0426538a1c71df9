"""MkDocs hook of this site: the docstrings are written with Sphinx's roles
(``:class:`~adaptmpc.core.ILQR```), which Markdown renders as the role's
name beside the code; this shows the code alone (the last component where
the name starts with ``~``, as Sphinx does)."""

from __future__ import annotations

import re
from typing import Any

_ROLE = re.compile(r":(?:class|func|meth|mod|data|attr|exc|obj|const):<code>(~?)([^<]+)</code>")


def _code(match: re.Match[str]) -> str:
    name = match.group(2)
    return f"<code>{name.rsplit('.', 1)[-1] if match.group(1) else name}</code>"


def on_page_content(html: str, **kwargs: Any) -> str:
    return _ROLE.sub(_code, html)
