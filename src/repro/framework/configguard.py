"""Configs are data: refuse config files and overrides that would make Hydra run code.

Hydra builds ``hydra.callbacks`` (any ``_target_``), applies ``hydra.job.env_set``
and hands ``hydra.job_logging`` to :func:`logging.config.dictConfig` *before* the
task function runs, so these are checked here, before Hydra starts
(:func:`check_argv`, called by :func:`repro.__main__.main`).  Scanned are every
YAML file under ``--config-dir`` (and ``--config-path``, and the folders of a
``hydra.searchpath`` override) and every command-line override.  Refused, unless
the environment variable :data:`ALLOW_ENV` is ``1``:

- any ``_target_`` key (also nested, in lists, in override values);
- ``hydra.callbacks``, ``hydra.job.env_set``, the ``class`` and ``()`` factories of
  ``hydra.job_logging`` / ``hydra.hydra_logging``, ``hydra.launcher.setup`` (shell
  lines of the submitit launcher), also when a file's ``# @package`` header or a
  defaults entry's ``@package`` places a config there;
- interpolations the scan cannot see through: ``oc.decode`` and ``oc.create`` (they build
  config nodes, e.g. a logging handler, from text) and resolvers that are not OmegaConf's or
  Hydra's own, anywhere; a value that is a single interpolation (it can bring a node from
  elsewhere in the config) where Hydra builds code (``hydra`` itself, ``hydra.job``,
  ``hydra.callbacks``, ``hydra.launcher``, ``hydra.sweeper``, the logging configs);
- what makes Hydra write outside the run directory: a logging handler's ``filename`` that is
  not ``${hydra.runtime.output_dir}/…`` (any other interpolation in the logging configs, an
  ``ext://`` object other than ``sys.stdout`` / ``sys.stderr``), a ``hydra.output_subdir``
  that is absolute, has a ``..`` segment or an interpolation, a ``hydra.job.name`` that is not
  a plain name (it names the log file);
- ``--experimental-rerun`` (it loads a pickle);
- a config option with a ``..`` path segment, in an override (``experiment=../../x``) or a
  defaults list: Hydra would load a file outside the scanned folders.

The configs shipped in ``repro/conf`` and Hydra's own are not scanned (installed
code).  The same scan refuses, with the file and line, a YAML file that does not
parse, and names a ``--config-dir`` that does not exist.  Its work is bounded: a file
larger than :data:`MAX_FILE_BYTES`, or whose YAML expands (aliases counted as often as
they are used) to more than :data:`MAX_NODES` nodes or :data:`MAX_DEPTH` levels, is
refused with its name (a "billion laughs" file would otherwise stall every run), and so is
an override longer than :data:`MAX_OVERRIDE_CHARS` (Hydra's parser takes seconds per 10 kB)
or one that Hydra's grammar does not parse.
"""

from __future__ import annotations

import argparse
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

from repro.base.environment import flag
from repro.errors import ConfigError

#: Set to ``1`` to let config files and overrides name code (callbacks, ``_target_``, env_set).
ALLOW_ENV = "REPRO_ALLOW_CONFIG_CODE"

#: The largest config file the scan reads (bytes).
MAX_FILE_BYTES = 256 * 1024
#: The most YAML nodes a config file may expand to (an alias counts as often as it is used).
MAX_NODES = 100_000
#: The deepest nesting of a config file's YAML (and of an override's value).
MAX_DEPTH = 100
#: The longest override (characters): Hydra's parser takes time quadratic in it.
MAX_OVERRIDE_CHARS = 10_000

_LOGGING = ("job_logging", "hydra_logging")
#: Where Hydra builds objects from a config node (relative to ``hydra``).
_CODE_ZONES = (("callbacks",), ("job_logging",), ("hydra_logging",), ("launcher",), ("sweeper",),
               ("job", "env_set"))
#: Resolvers whose results are values the scan can judge (OmegaConf's and Hydra's own).
_SEEN_THROUGH = {"oc.env", "oc.select", "oc.deprecated", "oc.dict.keys", "oc.dict.values", "hydra", "now",
                 "python_version"}
_RESOLVER = re.compile(r"(?<!\\)\$\{\s*([A-Za-z_][\w.\-]*)\s*:")
_LONE = re.compile(r"^\s*\$\{.*\}\s*$", re.S)
_OUTPUT_DIR = re.compile(r"^\$\{hydra[.:]runtime\.output_dir\}/")
_JOB_NAME = re.compile(r"\$\{hydra[.:]job\.name\}")
_STREAMS = ("ext://sys.stdout", "ext://sys.stderr")


@dataclass(frozen=True)
class Finding:
    """A key that would make Hydra run code, and where it was found."""

    where: str      # a file (with line when known) or "override 'x=y'"
    key: str        # the full dotted key
    reason: str     # what Hydra would do with it

    def describe(self) -> str:
        """One line for the user's message."""
        return f"{self.where}: {self.key} ({self.reason})"


def code_reason(path: tuple[str, ...]) -> str | None:
    """Why Hydra would run code for a config at the dotted ``path``, or None.

    Parameters
    ----------
    path
        The key's segments from the config root, e.g. ``("hydra", "callbacks", "x")``.
    """
    if "_target_" in path:
        return "_target_ names a function that Hydra calls"
    for i, seg in enumerate(path[:-1]):
        if seg != "hydra":
            continue
        rest = path[i + 1:]
        if rest[:1] == ("callbacks",):
            return "Hydra builds and calls hydra.callbacks before the run"
        if rest[:2] == ("job", "env_set"):
            return "hydra.job.env_set sets environment variables (PYTHONPATH, LD_PRELOAD, ...) of the job"
        if rest[:1] and rest[0] in _LOGGING and ({"class", "()"} & set(rest[1:])):
            return "logging.config.dictConfig builds the classes and factories of Hydra's logging config"
        if rest[:2] == ("launcher", "setup"):
            return "the submitit launcher runs hydra.launcher.setup as shell commands"
    return None


def _inside_run_dir(relative: str) -> bool:
    """Whether a path relative to the run directory stays in it (no ``..`` segment, not absolute)."""
    return bool(relative) and not relative.startswith(("/", "\\", "~")) and not _DOTDOT.search(relative)


def value_reason(path: tuple[str, ...], value: Any) -> str | None:
    """Why a config value at the dotted ``path`` is refused (code or a write outside the run
    directory), or None.

    Parameters
    ----------
    path
        The key's segments from the config root.
    value
        The value there (only strings are judged; None for a node).
    """
    text = getattr(value, "text", value)
    if not isinstance(text, str):
        return None
    resolvers = set(_RESOLVER.findall(text))
    builders = sorted(resolvers & {"oc.decode", "oc.create"})
    if builders:
        return (f"{builders[0]} builds config nodes (such as a logging handler) from text, which the scan "
                "cannot see")
    unknown = sorted(resolvers - _SEEN_THROUGH)
    if unknown:
        return f"the resolver {unknown[0]} is not OmegaConf's or Hydra's: the scan cannot see what it returns"
    if path[:1] != ("hydra",):
        return None
    rest = path[1:]
    if "${" in text and _LONE.match(text) and any(rest[:len(z)] == z or z[:len(rest)] == rest for z in _CODE_ZONES):
        return "a single interpolation where Hydra builds objects can bring in a node with code from elsewhere"
    if rest[:1] and rest[0] in _LOGGING:
        if rest[-1:] == ("filename",):
            inner = _JOB_NAME.sub("job", _OUTPUT_DIR.sub("", text, count=1))
            if not _OUTPUT_DIR.match(text) or "${" in inner or not _inside_run_dir(inner):
                return ("a logging handler would open a file outside the run directory (write "
                        "${hydra.runtime.output_dir}/<name>.log)")
        elif "${" in text:
            return "an interpolation in Hydra's logging config can name any object or file"
        if text.startswith("ext://") and text not in _STREAMS:
            return "logging.config imports the object named by ext://"
    if rest == ("output_subdir",) and ("${" in text or not _inside_run_dir(text.strip())):
        return "hydra.output_subdir outside the run directory: Hydra would overwrite the config files there"
    if rest == ("job", "name") and not re.fullmatch(r"[A-Za-z0-9_][\w.\-]*", text):
        return "hydra.job.name names the job's log file: a path in it writes outside the run directory"
    return None


_OUTSIDE = "a '..' in a config option loads a file outside the config folders, which is not scanned"
_DOTDOT = re.compile(r"(^|[/\\])\.\.([/\\]|$)")


def _leaves_folders(value: Any) -> bool:
    """Whether a config option (or a list or sweep of them) has a ``..`` path segment."""
    value = value.list if isinstance(getattr(value, "list", None), list) else value
    if isinstance(value, (list, tuple)):
        return any(_leaves_folders(v) for v in value)
    text = getattr(value, "text", value)
    return isinstance(text, str) and bool(_DOTDOT.search(text))


def _segments(key: str) -> tuple[str, ...]:
    return tuple(s for s in re.split(r"[./]", str(key)) if s)


def _walk(node: Any, path: tuple[str, ...]) -> Iterator[tuple[tuple[str, ...], Any]]:
    """Every key path in a parsed YAML or override value (dicts, lists, Hydra sweeps), with its
    value, depth first (without recursion)."""
    stack = [(path, node)]
    while stack:
        path, node = stack.pop()
        yield path, node
        if isinstance(getattr(node, "text", None), str):      # hydra's QuotedString
            continue
        items = getattr(node, "list", None)                    # hydra's ChoiceSweep: each choice is a value
        if isinstance(items, list):                            # of the same key
            stack += reversed([(path, v) for v in items])
            continue
        if isinstance(node, dict):
            children = [(path + _segments(getattr(k, "text", k)), v) for k, v in node.items()]
        elif isinstance(node, (list, tuple)):
            children = [(path + (str(i),), v) for i, v in enumerate(node)]
        else:
            continue
        stack += reversed(children)


def _package_prefixes(rel: Path, text: str) -> list[tuple[str, ...]]:
    """Where a config file's keys may land: its ``@package`` header (else its group), the root.

    All are checked (in this order), so that a header Hydra reads differently from
    this scanner cannot hide a key.
    """
    group = tuple(rel.parent.parts)
    out = []
    for line in text.splitlines():
        line = line.strip()
        if not line:
            continue
        m = re.match(r"^#\s*@package\s+(\S+)", line)
        if m:
            pkg = m.group(1)
            pkg = pkg.replace("_global_", "").replace("_group_", ".".join(group))
            out.append(_segments(pkg))
        elif not line.startswith("#"):
            break
    return list(dict.fromkeys((out or [group]) + [(), group]))


def _defaults_packages(cfg: Any) -> Iterator[tuple[str, ...]]:
    """The ``@package`` targets named by a config's defaults list (``- group@pkg: option``)."""
    defaults = cfg.get("defaults") if isinstance(cfg, dict) else None
    for entry in defaults if isinstance(defaults, list) else []:
        names = entry.keys() if isinstance(entry, dict) else [entry]
        for name in names:
            if isinstance(name, str) and "@" in name:
                yield _segments(name.split("@", 1)[1].replace("_global_", ""))


def _defaults_outside(cfg: Any) -> list[str]:
    """The defaults entries of a config that name a config through ``..``."""
    defaults = cfg.get("defaults") if isinstance(cfg, dict) else None
    out = []
    for entry in defaults if isinstance(defaults, list) else []:
        items = entry.items() if isinstance(entry, dict) else [(entry, None)]
        out += [str(k) for k, v in items if _leaves_folders(k) or _leaves_folders(v)]
    return out


def _line_of(text: str, key: str) -> int | None:
    for i, line in enumerate(text.splitlines(), 1):
        if re.search(rf"(^|[\s{{,'\"]){re.escape(key)}['\"]?\s*:", line):
            return i
    return None


def _expansion(root: Any, path: Path) -> None:
    """Refuse a YAML node graph that expands to more than :data:`MAX_NODES` nodes or
    :data:`MAX_DEPTH` levels, or that contains itself (aliases are shared nodes: each counts
    as often as it is used; counted without expanding and without recursion)."""
    import yaml

    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[Any, bool]] = [(root, False)]

    def children(node: Any) -> list:
        if isinstance(node, yaml.SequenceNode):
            return list(node.value)
        if isinstance(node, yaml.MappingNode):
            return [n for pair in node.value for n in pair]
        return []

    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            kids = children(node)
            size[key] = 1 + sum(size[id(k)] for k in kids)
            depth[key] = 1 + max((depth[id(k)] for k in kids), default=0)
            on_path.discard(key)
            if size[key] > MAX_NODES or depth[key] > MAX_DEPTH:
                what = (f"more than {MAX_NODES:,} nodes" if size[key] > MAX_NODES
                        else f"more than {MAX_DEPTH} levels")
                raise ConfigError(f"the config file {path} expands to {what} (aliases count each time they are "
                                  "used): the scan refuses it rather than stall", key=str(path),
                                  fix="shrink the file (fewer nested anchors and aliases), or move it out of "
                                      "the config folder")
            continue
        if key in size:
            continue
        if key in on_path:
            raise ConfigError(f"the config file {path} has an alias that contains itself", key=str(path),
                              fix="remove the recursive anchor")
        on_path.add(key)
        stack.append((node, True))
        stack += [(k, False) for k in children(node) if id(k) not in size]


def _load_yaml(path: Path, text: str) -> Any:
    """Parse a config file as Hydra does (OmegaConf's YAML loader), as plain containers, with
    its expansion bounded (:func:`_expansion`)."""
    import yaml
    from omegaconf._utils import get_yaml_loader

    loader = None
    try:
        loader = get_yaml_loader()(text)
        node = loader.get_single_node()
        if node is None:
            return None
        _expansion(node, path)
        data = loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}, line {mark.line + 1}, column {mark.column + 1}" if mark else str(path)
        problem = " ".join(str(getattr(exc, "problem", None) or exc).split())
        context = getattr(exc, "context", None)
        ctx_mark = getattr(exc, "context_mark", None)
        if context and ctx_mark is not None:
            problem += f" ({context} that starts at line {ctx_mark.line + 1})"
        raise ConfigError(f"malformed YAML in {where}: {problem}", key=str(path),
                          fix="correct the YAML syntax at that line") from None
    except RecursionError:
        raise ConfigError(f"the config file {path} nests more than the YAML reader can follow", key=str(path),
                          fix=f"nest at most {MAX_DEPTH} levels") from None
    finally:
        if loader is not None:
            loader.dispose()
    if not isinstance(data, (dict, list)):
        raise ConfigError(f"cannot read the config file {path}: it holds a {type(data).__name__}, not a mapping",
                          key=str(path), fix="a config file must hold a YAML mapping")
    return data


def scan_file(path: Path, root: Path) -> list[Finding]:
    """The code-running keys of one YAML config file (``root``: the config folder it is in).

    Raises
    ------
    ConfigError
        When the file does not parse (naming the file and line).
    """
    return _scan(path, root)[0]


def _scan(path: Path, root: Path) -> tuple[list[Finding], Any]:
    """:func:`scan_file`, and the file's content as plain containers (read and parsed once)."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
        if len(raw) > MAX_FILE_BYTES:
            raise ConfigError(f"the config file {path} is larger than {MAX_FILE_BYTES // 1024} KiB: the scan "
                              "refuses it rather than stall", key=str(path),
                              fix="split it, or move it out of the config folder")
        text = raw.decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read the config file {path}: {exc}", key=str(path),
                          fix="make it a readable UTF-8 YAML file, or remove it") from None
    data = _load_yaml(path, text)
    prefixes = _package_prefixes(path.relative_to(root), text)
    prefixes += [p + d for p in prefixes for d in _defaults_packages(data)]
    found: dict[tuple[str, ...], Finding] = {}      # by the key inside the file
    for prefix in prefixes:
        for keys, value in _walk(data, prefix):
            reason = code_reason(keys) or value_reason(keys, value)
            inner = keys[len(prefix):] if keys[:len(prefix)] == prefix else keys
            if reason is None or any(inner[:len(k)] == k for k in found):
                continue
            line = _line_of(text, keys[-1]) if inner else None
            found[inner] = Finding(f"{path}, line {line}" if line else str(path), ".".join(keys), reason)
    outside = [Finding(str(path), f"defaults: {entry}", _OUTSIDE) for entry in _defaults_outside(data)]
    return list(found.values()) + outside, data


def yaml_files(folder: Path) -> list[Path]:
    """Every ``*.yaml`` file under ``folder`` (the files Hydra may load), sorted.

    Symlinked folders are followed, as Hydra follows them (each real folder once).
    """
    out, seen = [], set()
    for here, dirs, files in os.walk(folder, followlinks=True):
        real = os.path.realpath(here)
        if real in seen:
            dirs[:] = []
            continue
        seen.add(real)
        out += [Path(here) / f for f in files if f.endswith(".yaml") and (Path(here) / f).is_file()]
    return sorted(out)


def scan_folder(folder: Path, flag: str) -> tuple[list[Finding], list[Path]]:
    """Scan every YAML file of a config folder.

    Returns
    -------
    findings, searchpath
        The code-running keys, and the folders named by ``hydra.searchpath`` in its files.

    Raises
    ------
    ConfigError
        When the folder does not exist or is not a folder, or a file does not parse.
    """
    if not folder.exists():
        raise ConfigError(f"the config folder {folder} does not exist", key=flag,
                          fix=f"give {flag} an existing folder (relative paths start at {Path.cwd()})")
    if not folder.is_dir():
        raise ConfigError(f"{folder} is not a folder", key=flag, fix=f"give {flag} a folder of YAML configs")
    findings, search = [], []
    for path in yaml_files(folder):
        found, data = _scan(path, folder)
        findings += found
        search += _searchpath_in(data)
    return findings, search


def _searchpath_in(cfg: Any) -> list[Path]:
    """The folders of a config file's ``hydra.searchpath`` (its content as plain containers)."""
    sp = ((cfg or {}).get("hydra") or {}).get("searchpath") if isinstance(cfg, dict) else None
    return [p for p in (_search_folder(s) for s in (sp if isinstance(sp, list) else [])) if p]


def _search_folder(entry: Any) -> Path | None:
    """The folder of a search path entry (``file://``, or a plain path); None for ``pkg://``."""
    entry = str(getattr(entry, "text", entry))
    if entry.startswith("pkg://") or entry.startswith("structured://"):
        return None
    if entry.startswith("file://"):
        entry = entry[len("file://"):]
    return Path(entry).expanduser().resolve()


def parse_overrides(overrides: list[str]) -> list[tuple[str, tuple[str, ...], Any]]:
    """Each override as ``(text, key path, parsed value)`` (Hydra's override grammar).

    A ``group@package=...`` override gives two entries (the group and the package
    it places the option at).

    Raises
    ------
    ConfigError
        For an override longer than :data:`MAX_OVERRIDE_CHARS`, nested deeper than
        :data:`MAX_DEPTH`, or that Hydra's grammar does not parse (with Hydra's message).
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = OverridesParser.create()
    out = []
    for text in overrides:
        key = re.sub(r"^[+~]+", "", text.partition("=")[0]).replace("@", ".").replace("/", ".") or "overrides"
        if len(text) > MAX_OVERRIDE_CHARS:
            raise ConfigError(f"the override {text[:40]!r}… has {len(text):,} characters, more than "
                              f"{MAX_OVERRIDE_CHARS:,} (Hydra's parser takes time quadratic in the length)", key=key,
                              fix="put large values in a config file (--config-dir) instead of the command line")
        if _bracket_depth(text) > MAX_DEPTH:
            raise ConfigError(f"the override {text[:40]!r}… nests more than {MAX_DEPTH} levels", key=key,
                              fix="use a config file for deeply nested values")
        try:
            ov = parser.parse_override(text)
            value = ov.value() if ov.value_type is not None else None
        except RecursionError:
            raise ConfigError(f"the override {text[:40]!r}… nests deeper than Hydra's parser can follow", key=key,
                              fix=f"nest at most {MAX_DEPTH} levels, or use a config file") from None
        except Exception as exc:  # noqa: BLE001 - Hydra's grammar refuses it: say so, with its words
            detail = " ".join(str(exc).split())
            detail = re.sub(r"\s*See https?://\S+ for details\.?", "", detail)[:300]
            raise ConfigError(f"cannot parse the override {text[:200]!r}: {detail}", key=key,
                              fix="write key=value in Hydra's override grammar; quote values with spaces or "
                                  "special characters ('...'), see https://hydra.cc/docs/advanced/override_grammar/basic/"
                              ) from None
        if _nesting(value) > MAX_DEPTH:
            raise ConfigError(f"the override {text[:40]!r}… nests more than {MAX_DEPTH} levels", key=key,
                              fix="use a config file for deeply nested values")
        if ov.package:
            out.append((text, _segments(ov.package.replace("_global_", "")), None))
        out.append((text, _segments(ov.key_or_group), value))
    return out


def _bracket_depth(text: str) -> int:
    """The deepest nesting of brackets ``[{(`` in an override's text, outside quotes (an upper bound
    of what Hydra's recursive parser will descend)."""
    deepest = depth = 0
    quote = None
    escaped = False
    for ch in text:
        if escaped:
            escaped = False
        elif ch == "\\":
            escaped = True
        elif quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "[{(":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]})":
            depth = max(0, depth - 1)
    return deepest


def _nesting(value: Any) -> int:
    """How deeply a parsed override value nests (without recursion)."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        node, depth = stack.pop()
        deepest = max(deepest, depth)
        node = node.list if isinstance(getattr(node, "list", None), list) else node
        if isinstance(node, dict):
            stack += [(v, depth + 1) for v in node.values()]
        elif isinstance(node, (list, tuple)):
            stack += [(v, depth + 1) for v in node]
    return deepest


def scan_overrides(overrides: list[str]) -> tuple[list[Finding], list[Path]]:
    """The code-running keys of the command-line overrides, and their ``hydra.searchpath`` folders."""
    findings: dict[str, Finding] = {}
    search = []
    for text, key, value in parse_overrides(overrides):
        for keys, node in _walk(value, key):
            reason = code_reason(keys) or value_reason(keys, node)
            if reason is not None and text not in findings:
                findings[text] = Finding(f"override {text!r}", ".".join(keys), reason)
        if len(key) and "." not in text.split("=", 1)[0] and _leaves_folders(value):
            findings.setdefault(text, Finding(f"override {text!r}", "/".join(key), _OUTSIDE))
        if key == ("hydra", "searchpath"):
            values = value if isinstance(value, list) else [value]
            search += [p for p in (_search_folder(v) for v in values if v is not None) if p]
    return list(findings.values()), search


class _ArgvError(Exception):
    pass


def _raise(*_args: Any, **_kw: Any) -> None:
    raise _ArgvError()


def hydra_args(argv: list[str]) -> argparse.Namespace | None:
    """argv parsed by Hydra's own argument parser, silently (None when Hydra would refuse it).

    ``--version`` also gives None: Hydra prints it and exits.
    """
    from hydra._internal.utils import get_args_parser

    parser = get_args_parser()
    parser.exit = _raise               # type: ignore[method-assign]  # no usage text, no exit
    parser.error = _raise              # type: ignore[method-assign]
    parser._print_message = lambda *a, **k: None   # type: ignore[method-assign]
    try:
        args, _unknown = parser.parse_known_args(argv)
    except _ArgvError:
        return None
    return args


def _config_path_folder(value: str) -> Path | None:
    """The folder of ``--config-path`` (relative to the package's ``__main__``), None for ``pkg://``."""
    if value.startswith("pkg://"):
        return None
    if value.startswith("file://"):
        value = value[len("file://"):]
    p = Path(value).expanduser()
    return p if p.is_absolute() else (Path(__file__).parents[1] / p).resolve()


def findings_of(argv: list[str]) -> list[Finding]:
    """Every code-running key of the config folders and overrides of a command line.

    Raises
    ------
    ConfigError
        A missing config folder, or a YAML file that does not parse.
    """
    args = hydra_args(argv)
    if args is None:
        return []
    folders: list[tuple[Path, str]] = []
    if args.config_dir:
        folders.append((Path(args.config_dir).expanduser().resolve(), "--config-dir"))
    if args.config_path and _config_path_folder(args.config_path):
        folders.append((_config_path_folder(args.config_path), "--config-path"))
    findings, search = scan_overrides(list(args.overrides or []))
    folders += [(p, "hydra.searchpath") for p in search]
    if args.experimental_rerun:
        findings.append(Finding(f"--experimental-rerun {args.experimental_rerun}", "--experimental-rerun",
                                "Hydra unpickles that file, which can run any code"))
    seen: set[Path] = set()
    while folders:
        folder, flag = folders.pop(0)
        if folder in seen:
            continue
        seen.add(folder)
        more, sp = scan_folder(folder, flag)
        findings += more
        folders += [(p, "hydra.searchpath") for p in sp]
    return findings


def allowed(env: dict[str, str] | None = None) -> bool:
    """True when the user opted in to config code (``REPRO_ALLOW_CONFIG_CODE=1``).

    Raises
    ------
    ConfigError
        For a value that is neither on nor off (naming the variable).
    """
    return flag(ALLOW_ENV, env)


def check_argv(argv: list[str], env: dict[str, str] | None = None) -> list[Finding]:
    """Refuse a command line whose config files or overrides would make Hydra run code.

    Returns
    -------
    list of Finding
        What was allowed because of the opt-in (empty when nothing was found).

    Raises
    ------
    ConfigError
        Naming each file (and line) or override and key, unless :data:`ALLOW_ENV` is set;
        also for a missing config folder or a YAML file that does not parse.
    """
    findings = findings_of(argv)
    if not findings or allowed(env):
        return findings
    lines = "; ".join(f.describe() for f in findings[:10])
    more = f" (and {len(findings) - 10} more)" if len(findings) > 10 else ""
    raise ConfigError(
        f"configs are data, but these keys would make Hydra run code or write outside the run directory: "
        f"{lines}{more}",
        key=findings[0].key,
        fix=f"remove these keys; if you wrote them and trust them, run with {ALLOW_ENV}=1")


def describe_allowed(findings: Iterable[Finding]) -> str:
    """The notice printed when :data:`ALLOW_ENV` let code-running keys through."""
    keys = ", ".join(sorted({f.key for f in findings}))
    return f"{ALLOW_ENV}=1: Hydra may run code named by {keys}"
