"""``docs/configuration.md``: every key of a train config and its env section, generated from the code.

The text of each key is the docstring under its field in :class:`trainers.config.TrainConfig` and
:class:`marl_arms.config.EnvConfig`, its default the base preset's, so the reference cannot drift from the code
(``tests/trainers/test_configs.py`` keeps the committed page equal to :func:`markdown`).

    marl-arms config reference > docs/configuration.md
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import json
from typing import Any

from marl_arms.config import EnvConfig
from trainers.config import FLAT_KEYS, SECTIONS, TrainConfig
from trainers.presets import preset_files


def field_docs(cls: type) -> dict[str, str]:
    """``field -> docstring`` of a dataclass whose fields carry a string literal right under them."""
    tree = ast.parse(inspect.getsource(cls))
    body = tree.body[0].body
    docs = {}
    for node, after in zip(body, body[1:]):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(after, ast.Expr) \
                and isinstance(after.value, ast.Constant) and isinstance(after.value.value, str):
            docs[node.target.id] = " ".join(inspect.cleandoc(after.value.value).split())
    return docs


def _default(value: Any) -> str:
    """A default as YAML-ish inline text (mappings summarised)."""
    if isinstance(value, dict):
        return "*(mapping, see below)*" if value else "`{}`"
    if dataclasses.is_dataclass(value):
        return "*(see below)*"
    return f"`{json.dumps(value)}`"


def _table(cls: type, defaults: dict[str, Any], prefix: str = "") -> list[str]:
    docs = field_docs(cls)
    rows = ["| key | default | meaning |", "|---|---|---|"]
    for f in dataclasses.fields(cls):
        text = docs.get(f.name, "").replace("|", "\\|")
        rows.append(f"| `{prefix}{f.name}` | {_default(defaults[f.name])} | {text} |")
    return rows


def _sections() -> list[str]:
    """One table per sub-config of :data:`trainers.config.SECTIONS`."""
    lines = []
    for name, cls in SECTIONS.items():
        note = " (null by default: no residual)" if name == "residual" else ""
        lines += [f"### `{name}` (`trainers.config.{cls.__name__}`){note}", "",
                  *_table(cls, dataclasses.asdict(cls()), f"{name}."), ""]
    return lines


def markdown() -> str:
    """The whole reference page."""
    base, env = TrainConfig().to_dict(), EnvConfig().to_dict()
    presets = [p.name for p in preset_files()]
    lines = [
        "# Configuration reference",
        "",
        "Generated from the code by `marl-arms config reference` (do not edit by hand). A run's `config.yaml` holds",
        "every key below; the defaults are the base preset (MAPPO on reach). The presets in `configs/` state only",
        "what differs from the base (`configs/README.md`): " + ", ".join(f"`{p}`" for p in presets) + ".",
        "`marl-arms config show TRAINER --task TASK` prints a resolved preset; `--set key.sub=value` overrides any",
        "key of a run (`python scripts/train_marl.py --set runner.algorithm.learning_rate=3e-4`). Unknown keys and",
        "wrong types are errors that name the key; options that were measured and not adopted are listed in",
        "[not-adopted.md](not-adopted.md) and refused at any value but their off-value.",
        "",
        "## The train config (`trainers.config.TrainConfig`)",
        "",
        *_table(TrainConfig, base),
        "",
        *_sections(),
        "Configs written before the sub-configs (every committed run record and release) use flat keys; they still",
        "load, and `--set` still takes them: " + ", ".join(f"`{k}` = `{'.'.join(v)}`" for k, v in FLAT_KEYS.items())
        + ".",
        "",
        "## `env` (`marl_arms.config.EnvConfig`)",
        "",
        *_table(EnvConfig, env, "env."),
        "",
        "The default reward terms (`env.rewards`; name -> weight and parameters, the sign in the weight):",
        "",
        "```yaml",
        *(f"{name}: {json.dumps(spec)}" for name, spec in env["rewards"].items()),
        "```",
        "",
        "## `runner` (rsl-rl-lib's train config)",
        "",
        "rsl-rl-lib's own `OnPolicyRunner` config; every component's keys are checked against the signature of the",
        "class its `class_name` names. The base preset's:",
        "",
        "```json",
        *json.dumps(base["runner"], indent=2).splitlines(),
        "```",
        "",
    ]
    return "\n".join(lines)
