"""The README's quick start and common tasks run as written (its fenced blocks, in a fresh folder),
and every command it names inline parses; the README stays a user's guide (no dates, no issue
numbers, at most 300 lines); the docs' tables agree with the code they describe. (`make docs`
builds the site with warnings as errors; CI runs it.)"""

import re
import shlex
from pathlib import Path

import pytest

from ropeclean_drake.cli import build_parser, main

README = Path(__file__).resolve().parent.parent / "README.md"
SECTION = README.read_text().split("## Quick start", 1)[1].split("<!-- guide end -->", 1)[0]
FENCE = re.compile(r"```(\w*)\n(.*?)```", re.S)


def commands(block: str) -> list[list[str]]:
    """The ``ropeclean`` command lines of a shell block, ``.venv/bin/`` and comments taken off."""
    out = []
    for line in block.splitlines():
        line = line.split(" #", 1)[0].strip().removeprefix(".venv/bin/")
        if line:
            argv = shlex.split(line)
            assert argv[0] == "ropeclean", f"a README block runs {line!r}"
            out.append(argv[1:])
    return out


def test_the_readme_is_a_users_guide():
    text = README.read_text()
    assert len(text.splitlines()) <= 300
    assert not re.search(r"\bissue #?\d+", text, re.I)
    assert not re.search(r"\b20\d\d-\d\d-\d\d\b", text)
    assert "DESIGN.md" not in text


BLOCKS = FENCE.findall(SECTION)
FILES = {body.splitlines()[0].removeprefix("# ").strip(): body for kind, body in BLOCKS if kind == "yaml"}
RUNS = [argv for kind, body in BLOCKS if kind not in ("yaml", "python") for argv in commands(body)]
EXPECT = {"analyse": "overall: usable", "bench": "exit code 0 (end)", "presets": "thesis-tuned", "report": "self-contained",
          "scenarios": "sim_step_30mm", "montecarlo": "ftic+dob", "simulate": "std (N)", "sysid": "fit (N, mm)"}


def test_the_readme_runs_what_its_sections_describe():
    ran = {argv[0] for argv in RUNS}
    assert {"scenarios", "presets", "simulate", "analyse", "sysid", "spectrum", "taguchi", "montecarlo", "bench"} <= ran
    assert {"my_wall.yaml", "my_gains.yaml"} <= set(FILES)
    assert sum(kind == "python" for kind, _ in BLOCKS) == 1


@pytest.mark.slow
@pytest.mark.parametrize("argv", RUNS, ids=[" ".join(a[:2]) for a in RUNS])
def test_each_command_runs_as_written(argv, tmp_path, monkeypatch, capsys):
    """In a fresh folder holding the files the README's YAML blocks name."""
    monkeypatch.chdir(tmp_path)
    for name, body in FILES.items():
        (tmp_path / name).write_text(body)
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert EXPECT.get(argv[0], "") in captured.out
    if argv[0] == "sysid":          # a long command shows its progress
        assert "sine experiment on the linear station" in captured.err and "6/6" in captured.err
    if "--csv" in argv:
        assert Path(argv[argv.index("--csv") + 1]).read_text().startswith("time_s,wall_offset_m,wall_angle_rad,")


def test_the_python_example_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    body, = [body for kind, body in BLOCKS if kind == "python"]
    exec(compile(body, "README.md", "exec"), {})
    assert capsys.readouterr().out.startswith("11.0 (11001, 2) ")   # sim_sine_0.4hz_30mm: 11 s at 1 kHz


def test_every_command_named_inline_parses():
    parser = build_parser()
    inline = [c for c in re.findall(r"`(ropeclean [^`]+)`", SECTION) if "|" not in c and "..." not in c]
    assert len(inline) >= 4
    for command in inline:
        parser.parse_args(shlex.split(command)[1:])


def test_the_hardware_guide_lists_every_exit_code():
    from ropeclean_drake.realtime.runner import EXIT_CODES
    guide = (README.parent / "docs" / "hardware.md").read_text().split("## Exit codes", 1)[1]
    codes = {int(m) for m in re.findall(r"^\|\s*(\d+)\s*\|", guide, re.M)}
    assert codes == set(EXIT_CODES.values()) | {2}


def test_every_page_of_the_docs_is_in_the_site_navigation():
    import yaml
    config = yaml.safe_load((README.parent / "mkdocs.yml").read_text().replace("!!python", "#"))

    def pages(nav):
        for item in nav:
            for value in item.values():
                yield from pages(value) if isinstance(value, list) else [value]
    listed = set(pages(config["nav"]))
    docs = README.parent / "docs"
    assert {str(p.relative_to(docs)) for p in docs.rglob("*.md")} <= listed
    assert "reference/cli.md" in listed     # written at build time by the hook


def test_the_docs_hooks_write_the_cli_reference_and_the_port_contract_from_the_code():
    import importlib.util
    spec = importlib.util.spec_from_file_location("docs_hooks", README.parent / "scripts" / "docs_hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    page = hooks.reference()
    for name in ("compare", "simulate", "analyse", "bench", "presets"):
        assert f"## ropeclean {name}" in page
    assert "| `--plant` | multibody |" in page and "| `--cutoff` | 0.5 1.0 2.0 3.0 5.0 |" in page
    design = (README.parent / "docs" / "design.md").read_text()
    assert hooks.PORT_TABLE in design
    table = hooks.on_page_markdown(design, None, None, None)
    assert "| `load_cell.force_measured` | out | 2 | N |" in table and hooks.PORT_TABLE not in table
