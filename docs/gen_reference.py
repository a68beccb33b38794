"""Build hook of the documentation site (``hooks:`` in mkdocs.yml) and generator of its parameter reference.

At build time, without writing anything into the source tree, the hook adds two pages:

- ``parameter_reference.md``: every key of every parameter-set kind
  (:data:`cdso_twin.scenario.MODEL_KINDS`) and of the scenario (:class:`cdso_twin.scenario.ScenarioSpec`
  and its sections), generated from the :func:`cdso_twin.params.param` metadata of the dataclass
  fields (type, unit, default, range or choices, plants, description), with the value each shipped
  file sets beside the default (``models/*.toml`` by kind, as ``cdso-twin models`` lists them;
  ``scenarios/*.toml`` for the scenario);
- ``index.md``: the repository's README.md, its links made relative to docs/.

and, on every page, turns a link to a repository file outside docs/ (``../examples/quickstart.py``)
into the file's path in code (the site holds only docs/): the link works when the Markdown is read
in the repository, and ``mkdocs build --strict`` has no dangling link.

The same file holds :class:`RstDocstrings`, the griffe extension (mkdocstrings ``extensions`` in
mkdocs.yml) that renders the package's reST habits (``:func:`` roles, ``::`` blocks, simple
tables) as Markdown on the API pages, without changing the code.

``python docs/gen_reference.py [OUT.md]`` prints (or writes) the parameter reference;
tests/test_docs.py checks it lists every field.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import sys
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

ROOT = Path(os.path.abspath(__file__)).parent.parent
DOCS = ROOT / "docs"

#: pages this hook generates: site path -> what it is generated from
GENERATED = {"parameter_reference.md": "param() metadata, models/*.toml, scenarios/*.toml",
             "index.md": "README.md"}

_MISSING = object()


# --------------------------------------------------------------------------------------------
# formatting


def _fmt_float(v: float) -> str:
    if v == 0.0 or not math.isfinite(v):
        return repr(v)
    if 1e-3 <= abs(v) < 1e5:
        text = f"{v:.10g}"
        return text if ("." in text or "e" in text) else text + ".0"
    mant, exp = f"{v:.6e}".split("e")
    mant = mant.rstrip("0").rstrip(".")
    return f"{mant}e{int(exp)}"


def fmt_value(v: Any) -> str:
    """A value as it is written in TOML (``true``, ``2e8``, ``"S1002"``, ``[1, 2]``; None: unset)."""
    if v is _MISSING:
        return "—"
    if v is None:
        return "unset"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return _fmt_float(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(fmt_value(x) for x in v) + "]"
    return str(v)


def fmt_type(tp: Any) -> str:
    origin = get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        return f"{fmt_type(args[0])} or unset"
    if origin is tuple:
        return f"list of {fmt_type(get_args(tp)[0])}"
    return getattr(tp, "__name__", str(tp))


def fmt_range(meta: dict) -> str:
    if meta.get("choices") is not None:
        return "one of " + ", ".join(fmt_value(c) for c in meta["choices"])
    parts = []
    for key, sym in (("gt", ">"), ("ge", "≥"), ("lt", "<"), ("le", "≤")):
        if meta.get(key) is not None:
            parts.append(f"{sym} {float(meta[key]):g}")
    return ", ".join(parts)


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _code(text: str) -> str:
    return f"`{text}`" if text not in ("", "—") else text


# --------------------------------------------------------------------------------------------
# the parameter reference


@dataclasses.dataclass
class Row:
    key: str            # dotted, relative to the parameter set (or the scenario)
    type: str
    unit: str
    default: Any
    range: str
    plants: str
    doc: str


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return _MISSING


def leaf_rows(cls: type, prefix: str = "", default_obj: Any = _MISSING) -> list[Row]:
    """Rows of the scalar fields of ``cls`` (no nested dataclasses), defaults from ``default_obj``
    when it is given (a nested section's default is its field's default instance)."""
    hints = get_type_hints(cls)
    rows = []
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            continue
        meta = dict(f.metadata)
        default = getattr(default_obj, f.name) if default_obj is not _MISSING else _default(f)
        plants = meta.get("plants")
        rows.append(Row(f"{prefix}{f.name}", fmt_type(tp), meta.get("unit", ""), default,
                        fmt_range(meta), ", ".join(plants) if plants else "", meta.get("doc", "")))
    return rows


def sections(cls: type) -> list[tuple[str, type, dict, Any]]:
    """(field name, class, metadata, default instance) of the nested dataclass fields of ``cls``."""
    hints = get_type_hints(cls)
    return [(f.name, hints[f.name], dict(f.metadata), _default(f))
            for f in dataclasses.fields(cls) if dataclasses.is_dataclass(hints[f.name])]


def all_keys(cls: type, prefix: str = "") -> list[str]:
    """Every leaf key of ``cls`` as a dotted name (nested sections included)."""
    keys = [r.key for r in leaf_rows(cls, prefix)]
    for name, sub, _, _ in sections(cls):
        keys += all_keys(sub, f"{prefix}{name}.")
    return keys


def lookup(data: dict, dotted: str) -> Any:
    node: Any = data
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return _MISSING
        node = node[part]
    return node


def _table(rows: list[Row], files: list[tuple[str, dict]]) -> list[str]:
    head = ["key", "type", "unit", "default"] + [f"`{name}`" for name, _ in files] + \
           ["range", "plants", "description"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        shipped = [_code(fmt_value(lookup(data, r.key))) for _, data in files]
        cells = [f"`{r.key}`", r.type, _code(r.unit), _code(fmt_value(r.default))] + shipped + \
                [r.range, r.plants, r.doc]
        out.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return out


def _first_line(obj: Any) -> str:
    doc = (obj.__doc__ or "").strip()
    return doc.split("\n\n")[0].replace("\n", " ") if doc else ""


def _section_note(owner: type, name: str) -> str:
    """What a nested section of the validity or safety set is (their modules name each one)."""
    from cdso_twin import safety, validity

    if owner is safety.SafetyParams and name in safety.MONITORS:
        unit, places, plants, desc = safety.MONITORS[name]
        return (f"Monitor: {desc}; value in `{unit}`, per {places}; plants: {', '.join(plants)}. "
                "`warn` and `trip` are in the unit of the value.")
    if owner is validity.ValidityParams and name in validity.CRITERIA:
        label, formula = validity.CRITERIA[name]
        return f"Criterion: {label}, {formula}."
    return ""


def _kind_block(title: str, anchor: str, cls: type, files: list[tuple[str, dict]], prefix: str,
                level: int = 2, intro: str = "") -> list[str]:
    h = "#" * level
    out = [f"{h} {title} {{#{anchor}}}", ""]
    line = _first_line(cls)
    out += [f"`{cls.__module__}.{cls.__qualname__}`" + (f": {line}" if line else ""), ""]
    if intro:
        out += [intro, ""]
    rows = leaf_rows(cls)
    if rows:
        out += _table(rows, files) + [""]
    return out + _nested(cls, anchor, prefix, "", _MISSING, files, level + 1)


def _nested(cls: type, anchor: str, title_prefix: str, key_prefix: str, default: Any,
            files: list[tuple[str, dict]], level: int) -> list[str]:
    """One subsection per nested section of ``cls`` (and theirs, one level down each)."""
    out: list[str] = []
    for name, sub, meta, sub_default in sections(cls):
        if default is not _MISSING:
            sub_default = getattr(default, name)
        sub_anchor = f"{anchor}-{name.replace('_', '-')}"
        out += [f"{'#' * level} `[{title_prefix}{name}]` {{#{sub_anchor}}}", ""]
        desc = meta.get("doc") or _first_line(sub)
        note = _section_note(cls, name)
        out += [f"`{sub.__module__}.{sub.__qualname__}`: {desc}" + (f" {note}" if note else ""), ""]
        out += _table(leaf_rows(sub, f"{key_prefix}{name}.", sub_default), files) + [""]
        out += _nested(sub, sub_anchor, f"{title_prefix}{name}.", f"{key_prefix}{name}.", sub_default, files,
                       min(level + 1, 6))
    return out


def _read(path: Path) -> dict:
    return tomllib.loads(path.read_text(encoding="utf-8"))


def scenario_files() -> list[tuple[str, dict]]:
    """The shipped scenarios (not the studies: a study has cases, a grid or a Monte Carlo sample)."""
    out = []
    for p in sorted((ROOT / "scenarios").glob("*.toml")):
        data = _read(p)
        if not ({"case", "grid", "monte_carlo"} & set(data)):
            out.append((p.stem, data))
    return out


def render_parameter_reference() -> str:
    """The Markdown of the parameter and scenario reference."""
    from cdso_twin import resources
    from cdso_twin.scenario import MODEL_KINDS, ModelRefs, ScenarioSpec

    by_kind: dict[str, list] = {k: [] for k in MODEL_KINDS}
    for info in resources.list_models():
        if info.kind in by_kind:
            by_kind[info.kind].append(info)
    refs = ModelRefs()
    out = [
        "# Parameter reference",
        "",
        "Generated when the site is built (`docs/gen_reference.py`) from the `param()` metadata of the",
        "parameter dataclasses (`cdso_twin.params.param`: unit, default, range or choices, plants,",
        "description) and from the shipped files. For each key:",
        "",
        "- **default**: the dataclass's value, taken when no file sets the key;",
        "- one column per shipped file of that kind (`models/<name>.toml`; for the scenario",
        "  `scenarios/<name>.toml`) with the value it sets, `—` where it does not set the key (the",
        "  default applies);",
        "- **range**: the admissible values (an error otherwise, exit code 2);",
        "- **plants**: the plants that model the key (blank: both); a key set for a plant that does",
        "  not model it is a notice.",
        "",
        "A scenario names one parameter set per kind in `[models]` and may override any key of it in",
        "a section of the kind's name (`[adhesion] mu_c = 0.06`, `--set rig.sensors.encoder_bits=20`).",
        "How the values are checked: [Parameter sets and validation](parameters.md); the sources of",
        "the values are in the comments of each file and on the [Decisions](decisions.md) page.",
        "",
        "| kind | class | shipped sets (default first) |",
        "|---|---|---|",
    ]
    for kind, cls in MODEL_KINDS.items():
        default = getattr(refs, kind, "")
        names = sorted((i.name for i in by_kind[kind]), key=lambda n: (n != default, n))
        out.append(f"| [`{kind}`](#{kind.replace('_', '-')}) | `{cls.__name__}` | "
                   + ", ".join(f"`{n}`" for n in names) + " |")
    out += ["| [scenario](#scenario) | `ScenarioSpec` | "
            + ", ".join(f"`scenarios/{n}.toml`" for n, _ in scenario_files()) + " |", ""]

    out += _kind_block("Scenario", "scenario", ScenarioSpec, scenario_files(), "", intro=(
        "The top-level keys of a scenario file (`scenarios/*.toml`) and its sections `[models]`, "
        "`[test]`, `[hil]`, `[output]`, `[solver]`; the sections named after a parameter-set kind "
        "(below) override keys of that set."))

    for kind, cls in MODEL_KINDS.items():
        default = getattr(refs, kind, "")
        infos = sorted(by_kind[kind], key=lambda i: (i.name != default, i.name))
        files = [(i.name, _read(Path(i.path))) for i in infos]
        intro = ("Shipped: " + "; ".join(f"`models/{i.name}.toml` ({i.description})" for i in infos)
                 + f". Default in `[models]`: `{default}`.") if infos else ""
        out += _kind_block(f"`{kind}`", kind.replace("_", "-"), cls, files, f"{kind}.", intro=intro)
    return "\n".join(out).rstrip() + "\n"


# --------------------------------------------------------------------------------------------
# links and the README as the Home page

_FENCE = re.compile(r"^(```|~~~)")
_LINK = re.compile(r"(?<!!)\[((?:[^\[\]]|\[[^\]]*\])*)\]\(([^()\s]+)\)")


def _outside_code(text: str, fn) -> str:
    """Apply ``fn`` to the lines outside fenced code blocks."""
    out, in_code = [], False
    for line in text.split("\n"):
        if _FENCE.match(line.strip()):
            in_code = not in_code
            out.append(line)
        else:
            out.append(line if in_code else fn(line))
    return "\n".join(out)


def rewrite_links(text: str, base: Path, page_dir: Path) -> str:
    """Links of a page whose source lies in ``base``, for the site page in ``page_dir`` (both folders):
    a target inside docs/ is made relative to page_dir, one outside becomes its repository path
    in code."""

    def one(m: re.Match) -> str:
        label, target = m.group(1), m.group(2)
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            return m.group(0)
        path, _, anchor = target.partition("#")
        full = Path(os.path.normpath(base / path))       # lexically: a symlinked file stays where it is linked
        try:
            full.relative_to(DOCS)
        except ValueError:
            try:
                rel = full.relative_to(ROOT).as_posix()
            except ValueError:
                return m.group(0)
            code = f"`{rel}`"
            return code if label.strip("`") == rel or label == code else f"{label} ({code})"
        new = os.path.relpath(full, page_dir).replace(os.sep, "/")
        return f"[{label}]({new}{'#' + anchor if anchor else ''})"

    return _outside_code(text, lambda line: _LINK.sub(one, line))


def readme_page() -> str:
    return rewrite_links((ROOT / "README.md").read_text(encoding="utf-8"), ROOT, DOCS)


# --------------------------------------------------------------------------------------------
# docstrings: the package writes reStructuredText habits that Markdown does not know

_ROLE = re.compile(r":(?:py:)?(?:func|class|mod|data|attr|meth|exc|obj|const):`~?([^`]+)`")
_RST_BORDER = re.compile(r"^\s*=+(?: +=+)+\s*$")


def rst_to_markdown(doc: str) -> str:
    """The docstring as mkdocstrings renders it well: Sphinx roles become code, a paragraph's
    closing ``::`` a colon (the indented block after it is a code block in Markdown too), and a
    reST simple table (``=== ===`` borders) a fenced text block."""
    doc = _ROLE.sub(r"`\1`", doc)
    out: list[str] = []
    lines = doc.split("\n")
    i = 0
    while i < len(lines):
        line = lines[i]
        if _RST_BORDER.match(line):
            block, borders = [], 0
            while i < len(lines) and borders < 3:
                borders += bool(_RST_BORDER.match(lines[i]))
                block.append(lines[i])
                i += 1
            if out and out[-1].strip():
                out.append("")
            out += ["```text", *block, "```", ""]
            continue
        if line.rstrip().endswith("::"):
            stripped = line.rstrip()[:-2].rstrip()
            line = (stripped + ":") if stripped else ""
        out.append(line)
        i += 1
    return "\n".join(out)


try:
    import griffe
except ImportError:                   # the hook and the reference do not need it
    griffe = None
else:
    class RstDocstrings(griffe.Extension):
        """griffe extension (mkdocs.yml, mkdocstrings ``extensions``): :func:`rst_to_markdown` on
        every docstring, in the documentation only (the code is not changed)."""

        def on_instance(self, *, obj, **kwargs) -> None:
            if obj.docstring is not None:
                obj.docstring.value = rst_to_markdown(obj.docstring.value)


# --------------------------------------------------------------------------------------------
# mkdocs hook


def on_files(files, config):
    from mkdocs.structure.files import File

    for uri, content in (("parameter_reference.md", render_parameter_reference()),
                         ("index.md", readme_page())):
        old = files.get_file_from_path(uri)
        if old is not None:
            files.remove(old)
        files.append(File.generated(config, uri, content=content))
    return files


def unescape_table_code(text: str) -> str:
    """``\\|`` inside a code span of a table row as ``|``: GitHub needs the escape there (else the
    pipe splits the cell), Python-Markdown takes a code span's pipe as text and would show the
    backslash."""
    def row(line: str) -> str:
        if not line.lstrip().startswith("|"):
            return line
        return re.sub(r"`[^`]*`", lambda m: m.group(0).replace("\\|", "|"), line)

    return _outside_code(text, row)


def on_page_markdown(markdown, page, config, files):
    if page.file.src_uri not in GENERATED:
        page_dir = (DOCS / page.file.src_uri).parent
        markdown = rewrite_links(markdown, page_dir, page_dir)
    return unescape_table_code(markdown)


if __name__ == "__main__":
    text = render_parameter_reference()
    if len(sys.argv) > 1:
        Path(sys.argv[1]).write_text(text, encoding="utf-8")
    else:
        sys.stdout.write(text)
