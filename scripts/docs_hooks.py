"""MkDocs hooks (``hooks:`` in mkdocs.yml), so that the docs' tables are the code's: the
command-line reference (reference/cli.md) written from ``ropeclean``'s own parser, every option
with the default the command takes; and the station port contract in the design page, from
``station.ports.CONTRACT_PORTS``. ``python scripts/docs_hooks.py`` prints the CLI page."""

from __future__ import annotations

import argparse
import os
import re

os.environ["COLUMNS"] = "100"   # argparse wraps its usage lines to the terminal's width

from ropeclean_drake.cli import build_parser  # noqa: E402
from ropeclean_drake.station.ports import CONTRACT_PORTS  # noqa: E402

PORT_TABLE = "<!-- port contract: written by scripts/docs_hooks.py -->"


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def _default(action: argparse.Action) -> str:
    value = action.default
    if isinstance(action, argparse._StoreTrueAction) or value in (None, argparse.SUPPRESS):
        return "required" if action.required else ""
    return _cell(" ".join(map(str, value)) if isinstance(value, (list, tuple)) else value)


def reference() -> str:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    helps = {choice.dest: choice.help for choice in sub._choices_actions}
    lines = ["# Command line", "",
             "`ropeclean COMMAND --help` prints the same. Written from the parser by "
             "`scripts/docs_hooks.py` at `make docs`.", "",
             "| command | what it does |", "|---|---|"]
    lines += [f"| [`{name}`](#ropeclean-{name}) | {_cell(helps.get(name, ''))} |" for name in sub.choices]
    for name, command in sub.choices.items():
        lines += ["", f"## ropeclean {name}", "", _cell(command.description or helps.get(name, "")), "",
                  "```", command.format_usage().strip().removeprefix("usage: "), "```", ""]
        rows = [a for a in command._actions if a.dest != "help"]
        if rows:
            lines += ["| argument | default | meaning |", "|---|---|---|"]
            for action in rows:
                flag = ", ".join(action.option_strings) or action.dest
                choices = f" One of: {', '.join(map(str, action.choices))}." if action.choices else ""
                meaning = (action.help or "") % {"default": action.default, "prog": command.prog} \
                    if action.help else ""
                meaning = re.sub(r"\s*\(default: [^()]*\)$", "", meaning)   # the default has its column
                lines.append(f"| `{flag}` | {_default(action)} | {_cell(meaning)}{choices} |")
    return "\n".join(lines) + "\n"



def port_table() -> str:
    rows = ["| port | direction | size | unit |", "|---|---|---:|---|"]
    rows += [f"| `{name}` | {d} | {n} | {unit} |" for name, (d, n, unit) in CONTRACT_PORTS.items()]
    return "\n".join(rows)


def on_page_markdown(markdown, page, config, files):
    """MkDocs hook: the port contract's table where a page asks for it."""
    return markdown.replace(PORT_TABLE, port_table())


def on_files(files, config):
    """MkDocs hook: the page, generated, among the docs' files."""
    from mkdocs.structure.files import File
    files.append(File.generated(config, "reference/cli.md", content=reference()))
    return files


if __name__ == "__main__":
    print(reference(), end="")
