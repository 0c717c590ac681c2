"""The docs' command-line reference (reference/cli.md), written from ``ropeclean``'s own parser so
that every option and its default are the ones the command takes. A MkDocs hook (``hooks:`` in
mkdocs.yml) adds the page at ``make docs``; ``python scripts/docs_cli_reference.py`` prints it."""

from __future__ import annotations

import argparse
import os
import re

os.environ["COLUMNS"] = "100"   # argparse wraps its usage lines to the terminal's width

from ropeclean_drake.cli import build_parser  # noqa: E402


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
             "`scripts/docs_cli_reference.py` at `make docs`.", "",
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



def on_files(files, config):
    """MkDocs hook: the page, generated, among the docs' files."""
    from mkdocs.structure.files import File
    files.append(File.generated(config, "reference/cli.md", content=reference()))
    return files


if __name__ == "__main__":
    print(reference(), end="")
