"""MkDocs hook: the documentation pages generated from the code at build time.

- scenes/fields.md: every scene field of sphcore.scene_fields.FIELDS (the one table of a scene
  file's keys), grouped by table: key, type, allowed values, default, unit, effect, meaning;
- scenes/built-in.md: the built-in scenes (sphcore/scenes/*.toml): name, description, particles,
  effects, the file's header comment and the file itself;
- cli.md: the options of `python -m sphcore.run` from its parser (sphcore.run.build_parser()):
  each option's flags, metavar, choices, default and help.

None of them is written by hand or checked in: on_files adds them to the build in memory. Each
generator is a function of no arguments that returns Markdown (tests/test_docs.py calls them).
The hook imports sphcore (the field table needs the compiled core's effect and solver lists), so
the package must be installed, or python/ on PYTHONPATH with the compiled module in it.
"""

from __future__ import annotations

import argparse
import html
import re
import tomllib
from importlib import resources

try:
    from sphcore import scene_fields
    from sphcore.run import build_parser
    from sphcore.scene import _PANEL_FIXED as PANEL_FIXED  # what a [[panel]] may not change
    from sphcore.scene import load_scene, scenes
except ImportError as e:  # say what to do, not only what failed
    raise ImportError(f"the documentation build imports sphcore ({e}): install it first (pip install "
                      "'.[docs]'), or put python/ on PYTHONPATH with the compiled sphcore._core in it") from e

FIELDS_PAGE = "scenes/fields.md"
SCENES_PAGE = "scenes/built-in.md"
CLI_PAGE = "cli.md"

# the arrays of tables ([[block]], [[obstacle]], [[panel]]): top-level fields whose dataclass
# attribute is not their key (scene.py's _ARRAYS)
ARRAYS = tuple(f.name for f in scene_fields.fields_of("") if f.name != f.attr)

# What a value of each field type is, in a scene file's words (the allowed values come from the
# type's own describe(), the words validation uses). A new type in scene_fields needs a line here:
# type_words() raises for one it does not know.
TYPE_WORDS = {
    "String": "string",
    "Bool": "boolean",
    "Number": "number",
    "Integer": "integer",
    "Choice": "string (one of a set)",
    "Vec3": "list of 3 numbers",
    "Count3": "list of 3 integers",
    "Interval": "list of 2 numbers",
    "Table": "table",
}


# ---------------------------------------------------------------------------------------------
# Markdown text

_MD_SPECIAL = re.compile(r"([\\`*_\[\]|#])")
_QUOTED = re.compile(r'"([^"\s]{0,40})"')  # a short quoted value: "clamp", "", "float32"


def md_text(text: str) -> str:
    """Plain text (a field's documentation, an option's help) as Markdown that renders as written:
    HTML and Markdown's special characters escaped, short quoted values as code."""
    parts = []
    last = 0
    for m in _QUOTED.finditer(text):
        parts.append(_escape(text[last:m.start()]))
        parts.append(code(f'"{m.group(1)}"'))
        last = m.end()
    parts.append(_escape(text[last:]))
    return "".join(parts)


def _escape(text: str) -> str:
    return _MD_SPECIAL.sub(r"\\\1", html.escape(text, quote=False))


def code(text: str) -> str:
    """Inline code of `text` (with enough backticks around it)."""
    ticks = "``" if "`" in text else "`"
    pad = " " if text.startswith("`") or text.endswith("`") else ""
    return f"{ticks}{pad}{text}{pad}{ticks}"


def cell(text: str) -> str:
    """Text for a table cell (no line breaks; pipes escaped)."""
    return " ".join(text.split()).replace("|", "\\|")


# ---------------------------------------------------------------------------------------------
# The scene field reference


def tables() -> list[str]:
    """The tables of a scene file, in the field table's order: "" (the top level), then each
    sub-table and array of tables that has fields of its own."""
    out = [""]
    for f in scene_fields.FIELDS:
        if f.table and f.table not in out:
            out.append(f.table)
    return out


def table_heading(table: str) -> str:
    if not table:
        return "Top level"
    return f"[[{table}]]" if table in ARRAYS else f"[{table}]"


def table_anchor(table: str) -> str:
    return "top-level" if not table else f"table-{table}"


def field_anchor(f) -> str:
    return f.name  # the dotted key itself: fields.md#dfsph.density_tolerance


def type_words(f) -> str:
    kind = type(f.type).__name__
    if kind == "Custom":
        return f.type.describe()
    if kind not in TYPE_WORDS:
        raise ValueError(f"docs/hooks/generate.py: no words for field type {kind} (field {f.name}): add it to TYPE_WORDS")
    return TYPE_WORDS[kind]


def allowed_words(f) -> str:
    """The values a field allows, as Markdown: its type's own description (what validation checks);
    a choice's values as code, with their old names."""
    t = f.type
    if isinstance(t, scene_fields.Choice):
        text = ", ".join(code(f'"{c}"') for c in t.choices)
        for old, new in t.aliases.items():
            text += f" ({code(repr_toml(old))} still works, the old name of {code(repr_toml(new))})"
        return text
    if isinstance(t, scene_fields.Table):
        return f"the keys of [{code(table_heading(f.name))}](#{table_anchor(f.name)})"
    return md_text(t.describe())


def repr_toml(value: str) -> str:
    return f'"{value}"'


def default_words(f) -> str:
    text = scene_fields.default_text(f)
    if f.default is scene_fields.REQUIRED:
        return "required"
    if isinstance(f.type, scene_fields.Table):
        return "no table" if f.type.optional else "the table's defaults"
    if f.name == "effects":
        return "the effects whose parameters are not off"
    if text == "":
        return "none" if f.name in ARRAYS else code('""')
    return code(text)


def effect_words(f) -> str:
    if not f.effect:
        return ""
    off = scene_fields.EFFECTS[f.effect][1]
    off_text = "no table" if off is None else ("none" if off == () else code(_value_text(off)))
    return f"the parameter of the effect {code(f.effect)} (off: {off_text})"


def _value_text(v) -> str:
    if isinstance(v, tuple):
        return "[" + ", ".join(f"{x:g}" for x in v) + "]"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def key_of(f) -> str:
    """The key as a scene file writes it in its table."""
    if isinstance(f.type, scene_fields.Table):
        return f"[{f.name}]"
    if f.name in ARRAYS:
        return f"[[{f.name}]]"
    return f.leaf


def field_entry(f) -> str:
    """One field: a heading (anchored by its dotted name) and its attributes, then its meaning."""
    lines = [f"### {code(key_of(f))} {{ #{field_anchor(f)} data-toc-label=\"{key_of(f)}\" }}", ""]
    lines.append(f"- **Type:** {md_text(type_words(f))}")
    if type(f.type).__name__ not in ("String", "Bool", "Custom"):  # there the type says it all
        lines.append(f"- **Allowed:** {allowed_words(f)}")
    lines.append(f"- **Default:** {default_words(f)}")
    if f.unit:
        lines.append(f"- **Unit:** {md_text(f.unit)}")
    if f.effect:
        lines.append(f"- **Effect:** {effect_words(f)}")
    keys = array_keys(f)
    if keys:
        lines.append(f"- **Keys:** {keys}")
    lines += ["", md_text(_sentence(scene_fields.doc_of(f))), ""]
    return "\n".join(lines)


def array_keys(f) -> str:
    """Where the keys of an array of tables are: its section of this page ([[block]]), the guide's
    section on obstacles (their keys are sphcore/obstacles.py's), or for [[panel]] the scene's own
    top-level fields but those that panels share."""
    if f.name not in ARRAYS:
        return ""
    if f.name in tables():
        return f"[its section](#{table_anchor(f.name)})"
    if f.name == "obstacle":
        return ("`shape` and its geometry: [Writing scenes, obstacles](guide.md#obstacles); a moving one's "
                "`[obstacle.motion]`: [moving obstacles](guide.md#motion)")
    if f.name == "panel":
        shared = sorted(k for k in PANEL_FIXED if k in {g.name for g in scene_fields.fields_of("")})
        return ("any top-level field except those the panels share: " + ", ".join(code(k) for k in shared) +
                " ([Writing scenes, panels](guide.md#panels))")
    raise ValueError(f"docs/hooks/generate.py: where are the keys of [[{f.name}]]? (array_keys)")


def _sentence(text: str) -> str:
    """The text as a sentence's end: with a full stop (the table's texts begin in lower case, as
    definitions: "rho0, the fluid's density at rest")."""
    text = text.strip()
    return text if not text or text.endswith((".", "!", "?", ".)")) else text + "."


def summary_table(table: str) -> str:
    rows = ["| key | type | default | unit |", "|---|---|---|---|"]
    for f in scene_fields.fields_of(table):
        rows.append(f"| [{code(key_of(f))}](#{field_anchor(f)}) | {cell(md_text(type_words(f)))} | "
                    f"{cell(default_words(f))} | {cell(md_text(f.unit))} |")
    return "\n".join(rows)


def field_reference_markdown() -> str:
    """The scene field reference: every field of scene_fields.FIELDS, a section per table."""
    out = [
        "# Scene field reference",
        "",
        "Every key a scene file may hold, generated from the field table of "
        "`sphcore/scene_fields.py` (`FIELDS`) when this site is built: the table that also makes "
        "the `Scene` dataclasses, validates each value (a `SceneError` names the field, the value "
        "and what is allowed) and feeds the solver. Units are SI. "
        "[Writing scenes](guide.md) explains how the tables fit together.",
        "",
        "Tables: " + ", ".join(f"[{code(table_heading(t))}](#{table_anchor(t)})" for t in tables() if t) + ".",
        "",
    ]
    for table in tables():
        heading = table_heading(table)
        out += [f"## {code(heading) if table else heading} {{ #{table_anchor(table)} }}", ""]
        if table:
            parent = scene_fields.field(table)
            out += [md_text(_sentence(scene_fields.doc_of(parent))), ""]
        out += [summary_table(table), ""]
        out += [field_entry(f) for f in scene_fields.fields_of(table)]
    return "\n".join(out).rstrip() + "\n"


# ---------------------------------------------------------------------------------------------
# The built-in scenes


def scene_file_text(name: str) -> str:
    return (resources.files("sphcore") / "scenes" / f"{name}.toml").read_text(encoding="utf-8")


def header_comment(text: str) -> str:
    """The comment lines a scene file starts with, as one paragraph."""
    lines = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("#").strip())
    return " ".join(lines)


def builtin_scenes_markdown() -> str:
    """The built-in scenes: for each, its description, size, effects, header comment and file."""
    names = scenes()
    out = [
        "# Built-in scenes",
        "",
        "The scenes that ship with sphcore (`sphcore/scenes/*.toml`), listed from that folder when "
        "this site is built. Run one by name, `python -m sphcore.run --scene NAME`, or load it in "
        "Python with `sphcore.load_scene(\"NAME\")`; copy its file to start a scene of your own "
        "([Writing scenes](guide.md)).",
        "",
        "| scene | particles | effects | what it shows |",
        "|---|---|---|---|",
    ]
    loaded = {n: load_scene(n) for n in names}
    for n in names:
        s = loaded[n]
        out.append(f"| [{code(n)}](#{n}) | {s.n_particles:,} | {cell(', '.join(s.effects))} | "
                   f"{cell(md_text(s.description))} |")
    out.append("")
    for n in names:
        s, text = loaded[n], scene_file_text(n)
        tomllib.loads(text)  # a broken built-in scene fails the build, not the reader
        facts = [f"{s.n_particles:,} particles", f"pressure solver {code(s.pressure_solver)}",
                 f"{code(s.time_stepping)} time steps", f"walls {code(s.wall_boundary)}"]
        if s.panels:
            facts.append(f"{len(s.panels)} panels side by side")
        out += [f"## {code(n)} {{ #{n} }}", "", md_text(_sentence(s.description)), "",
                "; ".join(facts) + ". Effects: " + ", ".join(code(e) for e in s.effects) + ".", ""]
        comment = header_comment(text)
        if comment:
            out += [md_text(comment), ""]
        out += [f"```bash\npython -m sphcore.run --scene {n}\n```", "",
                f'??? example "{n}.toml"', "", "    ```toml"]
        out += [("    " + line).rstrip() for line in text.rstrip("\n").splitlines()]
        out += ["    ```", ""]
    return "\n".join(out).rstrip() + "\n"


# ---------------------------------------------------------------------------------------------
# The command line


def _flags(action: argparse.Action) -> str:
    if not action.option_strings:
        return action.metavar or action.dest
    takes_value = action.nargs != 0
    metavar = action.metavar or (action.dest.upper() if not action.choices else "{" + ",".join(action.choices) + "}")
    return ", ".join(f"{o} {metavar}" if takes_value else o for o in action.option_strings)


def _help(action: argparse.Action, prog: str) -> str:
    text = action.help or ""
    if "%(" in text:  # argparse's own expansion of %(default)s and the like
        text = text % {**vars(action), "prog": prog}
    return text


def cli_markdown() -> str:
    """The options of `python -m sphcore.run`, from its argparse parser."""
    parser = build_parser()
    exclusive = {}
    for group in parser._mutually_exclusive_groups:
        for a in group._group_actions:
            exclusive[a.dest] = [o.option_strings[0] for o in group._group_actions if o is not a]
    out = [
        "# Command line",
        "",
        f"`{parser.prog}` (also installed as `sphcore-run`): {md_text(parser.description or '')}",
        "",
        "Generated from the command's own parser (`sphcore.run.build_parser()`) when this site is "
        f"built; `{parser.prog} --help` prints the same options, the built-in scenes and the scene "
        "fields.",
        "",
        "```text",
        parser.format_usage().strip(),
        "```",
        "",
        "| option | what it does | default |",
        "|---|---|---|",
    ]
    entries = []
    for a in parser._actions:
        if isinstance(a, argparse._HelpAction):
            continue
        flag = a.option_strings[0] if a.option_strings else a.dest
        anchor = flag.lstrip("-")
        default = "" if a.default in (None, False, argparse.SUPPRESS) else _default_value(a.default)
        out.append(f"| [{code(flag)}](#{anchor}) | {cell(md_text(_first_clause(_help(a, parser.prog))))} | "
                   f"{code(default) if default else ''} |")
        entry = [f"## {code(_flags(a))} {{ #{anchor} data-toc-label=\"{flag}\" }}", "",
                 md_text(_sentence(_help(a, parser.prog))), ""]
        facts = []
        if a.choices:
            facts.append("**Choices:** " + ", ".join(code(str(c)) for c in a.choices))
        if default:
            facts.append(f"**Default:** {code(default)}")
        if a.nargs == 0:
            facts.append("**A switch** (takes no value)")
        if a.dest in exclusive:
            facts.append("**Excludes:** " + ", ".join(f"[{code(o)}](#{o.lstrip('-')})" for o in exclusive[a.dest]))
        entry += [f"- {fact}" for fact in facts]
        entries.append("\n".join(entry).rstrip() + "\n")
    out += ["", "The scene list and the scene fields that `--help` also prints are the pages "
            "[Built-in scenes](scenes/built-in.md) and [Scene field reference](scenes/fields.md).", ""]
    out += entries
    return "\n".join(out).rstrip() + "\n"


def _default_value(v) -> str:
    if isinstance(v, tuple):  # --size
        return "x".join(str(x) for x in v)
    return str(v)


def _first_clause(text: str) -> str:
    """An option's help up to its first parenthesis or semicolon, for the summary table."""
    short = re.split(r" \(|; ", text, maxsplit=1)[0]
    return short


# ---------------------------------------------------------------------------------------------
# MkDocs events

GENERATED = {
    FIELDS_PAGE: field_reference_markdown,
    SCENES_PAGE: builtin_scenes_markdown,
    CLI_PAGE: cli_markdown,
}


def on_files(files, config):
    """Adds the generated pages to the build (they exist only in memory)."""
    from mkdocs.structure.files import File

    for path, generate in GENERATED.items():
        if files.get_file_from_path(path) is not None:
            raise ValueError(f"docs/{path} is generated by docs/hooks/generate.py at build time; "
                             "remove the file from docs/")
        files.append(File.generated(config, path, content=generate()))
    return files
