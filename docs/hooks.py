"""MkDocs hook: a link from a page to a file of the repository outside docs/ (a block's README,
benchmarks/README.md) reads as that file's path on the site, which serves docs/ only; on GitHub
the page's link stays a link. A link to a file that does not exist is left as it is, so that
``mkdocs build --strict`` fails on it."""

from __future__ import annotations

import re
from pathlib import Path

_LINK = re.compile(r"\[([^\]\n]+)\]\(((?:\.\./)+[^)\s#]+)(#[^)\s]*)?\)")


def on_page_markdown(markdown, page, config, files):
    docs = Path(config["docs_dir"]).resolve()
    root = docs.parent
    folder = (docs / page.file.src_path).parent

    def repository_path(match: re.Match) -> str:
        target = (folder / match.group(2)).resolve()
        if target.is_relative_to(docs) or not target.is_relative_to(root) or not target.exists():
            return match.group(0)
        path = target.relative_to(root).as_posix()
        text = match.group(1)
        return f"`{path}`" if text.strip("`") == path else f"{text} (`{path}`)"

    return _LINK.sub(repository_path, markdown)
