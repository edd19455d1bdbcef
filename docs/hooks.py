"""MkDocs hook: the command-line reference is written from the parsers themselves.

``<!-- dhdyn-cli -->`` in a page becomes the ``--help`` of ``dhdyn`` and of every command, so
the reference cannot go stale: a renamed option changes the page on the next build.
"""

from __future__ import annotations

import argparse

MARKER = "<!-- dhdyn-cli -->"


def _help_texts() -> list[tuple[str, str]]:
    from dhdyn.cli.main import build_parser

    parser = build_parser()
    texts = [("dhdyn", parser.format_help())]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                texts.append((f"dhdyn {name}", sub.format_help()))
    return texts


def on_page_markdown(markdown: str, page, config, files) -> str:
    if MARKER not in markdown:
        return markdown
    parts = []
    for title, text in _help_texts():
        parts.append(f"## `{title}`\n\n```text\n{text.rstrip()}\n```\n")
    return markdown.replace(MARKER, "\n".join(parts))
