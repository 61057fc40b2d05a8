"""A campaign and its variants.

A campaign is one scenario, keys fixed for every variant (``--set``), a grid (``--grid``: the
Cartesian product of value lists), random keys (``--random KEY=DIST``: one draw per seed) and
a number of seeds (``--seeds N``: every grid point is run with ``plant.seed`` = 0..N-1). It
comes from the command line or from a sweep file (:class:`SweepFile`), validated with the
scenario loader's YAML reader and error style (``file:line: key: reason``).

:func:`expand` turns a campaign into its variants, in order (grid points in the order of the
``--grid`` options, the last key fastest, then seeds), and :func:`validate` loads every
variant as a scenario (``load_scenario`` with the variant's overrides) before anything runs;
the first variant that does not validate is one :class:`CampaignError`.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from hqp_bench.scenario.errors import ScenarioError, format_key

from hqp_bench.scenario.loading import load_scenario, resolve_scenario

from hqp_bench.scenario.placement import _locate, _reason

from hqp_bench.scenario.schema import Scenario

from hqp_bench.io.files import read_input_text
from hqp_bench.scenario.yaml_lines import _parse_yaml, load_yaml_value

ENGINES = ("processes", "ray")
#: the most variants a campaign may have: every one is validated before anything runs (a 2-core
#: host validates ~33 a second, so 20,000 take ten minutes, with a progress line every 2 s) and
#: each is a run of seconds
MAX_VARIANTS = 20_000
RECORD_MODES = ("all", "none", "failed")
SEED_KEY = "plant.seed"


class CampaignError(Exception):
    """Bad campaign input: one line, exit code 2, nothing runs."""


# ============================================================================ values


def yaml_text(value: Any) -> str:
    """``value`` as one line of YAML that reads back as the same value (``1e-05`` -> ``1.0e-05``:
    PyYAML reads a float without a dot as a string)."""
    s = yaml.safe_dump(value, default_flow_style=True, width=math.inf, allow_unicode=True)
    s = s.strip()
    if s.endswith("\n..."):
        s = s[: -len("\n...")].strip()
    elif s.endswith("..."):
        s = s[: -3].strip()
    return s


def split_values(text: str) -> list[str]:
    """``0.5,1,[1,2]`` -> ``["0.5", "1", "[1,2]"]``: commas inside brackets or quotes stay."""
    out, depth, quote, cur = [], 0, "", ""
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
            continue
        cur += ch
    out.append(cur.strip())
    return out


def _short(text: str, limit: int = 40) -> str:
    return repr(text) if len(text) <= limit else repr(text[:limit - 3]) + "..."


_FLOAT = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)$")


def parse_value(text: str, where: str) -> Any:
    """A value given on the command line, read as YAML; ``1e-4`` is a number (YAML 1.1 reads
    an exponent without a dot as a string)."""
    try:  # the scenario files' reader and its guards (aliases, recursion, depth)
        value = load_yaml_value(text, where) if text.strip() else None
    except ScenarioError as exc:
        raise CampaignError(f"{where}: value {_short(text)} is not valid YAML: "
                            f"{exc.reason}") from None
    if isinstance(value, str) and _FLOAT.match(value.strip()):
        value = float(value)
    return value


def _check_key(key: str, where: str) -> str:
    key = key.strip()
    if not key or not re.fullmatch(r"[^=\s]+", key):
        raise CampaignError(f"{where}: expected KEY=VALUES with a key path such as "
                            "events[0].duration or tasks.T1.kp")
    return key


# ============================================================================ distributions


@dataclass(frozen=True)
class Distribution:
    """``uniform(a,b)``, ``normal(mu,sigma)`` or ``choice(a,b,c)``; drawn with a numpy Generator."""

    kind: str
    args: tuple
    text: str

    def draw(self, rng: np.random.Generator) -> Any:
        if self.kind == "uniform":
            return float(rng.uniform(*self.args))
        if self.kind == "normal":
            return float(rng.normal(*self.args))
        return self.args[int(rng.integers(len(self.args)))]


_DIST = re.compile(r"^\s*(uniform|normal|choice)\s*\((.*)\)\s*$", re.S)


def parse_distribution(text: str, where: str) -> Distribution:
    m = _DIST.match(str(text))
    if not m:
        raise CampaignError(f"{where}: {str(text)!r} is not a distribution (use uniform(a,b), "
                            "normal(mu,sigma) or choice(a,b,c))")
    kind, inner = m.group(1), m.group(2)
    args = tuple(parse_value(t, where) for t in split_values(inner)) if inner.strip() else ()
    if kind in ("uniform", "normal"):
        names = ("a", "b") if kind == "uniform" else ("mu", "sigma")
        if len(args) != 2:
            raise CampaignError(f"{where}: {kind} takes 2 numbers ({', '.join(names)}), got {len(args)}")
        for n, a in zip(names, args):
            if isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a):
                raise CampaignError(f"{where}: {kind}: {n} must be a finite number (got {a!r})")
        args = tuple(float(a) for a in args)
        if kind == "uniform" and not args[0] < args[1]:
            raise CampaignError(f"{where}: uniform(a,b) needs a < b (got {args[0]:g}, {args[1]:g})")
        if kind == "normal" and args[1] < 0:
            raise CampaignError(f"{where}: normal(mu,sigma) needs sigma >= 0 (got {args[1]:g})")
    elif not args:
        raise CampaignError(f"{where}: choice needs at least one value")
    return Distribution(kind, args, f"{kind}({', '.join(yaml_text(a) for a in args)})")


# ============================================================================ the campaign


@dataclass
class Axis:
    """One swept key: its column name (as given), and its values with their YAML text."""

    key: str
    values: list[Any]
    texts: list[str]


@dataclass
class PlotSpec:
    metrics: list[str] = field(default_factory=lambda: ["max_dtau"])
    log_x: bool = False
    log_y: bool = False
    reference: float | None = None  # a horizontal line in the first metric's unit
    reference_label: str = ""


@dataclass
class Campaign:
    scenario: Path
    sets: list[str] = field(default_factory=list)  # KEY=VALUE override specs
    grid: list[Axis] = field(default_factory=list)
    random: list[tuple[str, Distribution]] = field(default_factory=list)
    seeds: int | None = None  # None: one run per grid point, the scenario's own plant.seed
    random_seed: int = 0
    plot: PlotSpec = field(default_factory=PlotSpec)
    record: str = "failed"
    workers: int | None = None
    engine: str = "processes"
    ray_address: str | None = None
    description: str = ""
    source: str = ""  # the sweep file, "" from the command line

    @property
    def keys(self) -> list[str]:
        """The swept keys, as columns: grid keys, then random keys."""
        return [a.key for a in self.grid] + [k for k, _ in self.random]

    def check(self) -> None:
        seen: dict[str, str] = {}
        for spec in self.sets:
            seen.setdefault(spec.partition("=")[0].strip(), "--set")
        for key, what in [(a.key, "--grid") for a in self.grid] + [(k, "--random") for k, _ in self.random]:
            if key in seen:
                raise CampaignError(f"{what} {key}: the key is also given by {seen[key]}")
            seen[key] = what
        if self.seeds is not None and SEED_KEY in seen:
            raise CampaignError(f"--seeds {self.seeds}: {SEED_KEY} is also given by {seen[SEED_KEY]} "
                                "(--seeds sets it to 0..N-1)")
        if self.seeds is not None and self.seeds < 1:
            raise CampaignError(f"--seeds: must be >= 1 (got {self.seeds})")
        if self.workers is not None and self.workers < 1:
            raise CampaignError(f"--workers: must be >= 1 (got {self.workers})")
        if self.engine not in ENGINES:
            raise CampaignError(f"--engine: must be one of {', '.join(ENGINES)} (got {self.engine!r})")
        if self.record not in RECORD_MODES:
            raise CampaignError(f"--record: must be one of {', '.join(RECORD_MODES)} (got {self.record!r})")
        if self.ray_address and self.engine != "ray":
            raise CampaignError("--ray-address: goes with --engine ray")

    def describe(self) -> dict:
        """The campaign as plain data (``results.json``, ``summary.md``)."""
        return {
            "scenario": str(self.scenario), "source": self.source, "description": self.description,
            "set": list(self.sets), "grid": {a.key: a.values for a in self.grid},
            "random": {k: d.text for k, d in self.random}, "seeds": self.seeds,
            "random_seed": self.random_seed, "plot": self.plot.metrics,
        }


def grid_axis(spec: str) -> Axis:
    """``--grid KEY=V1,V2,...``."""
    where = f"--grid {spec}"
    if "=" not in spec:
        raise CampaignError(f"{where}: expected KEY=V1,V2,...")
    key, _, text = spec.partition("=")
    key = _check_key(key, where)
    texts = split_values(text)
    if not text.strip() or any(not t for t in texts):
        raise CampaignError(f"{where}: needs a comma-separated list of values (an empty value at "
                            f"position {[i for i, t in enumerate(texts) if not t][0] + 1})"
                            if text.strip() else f"{where}: needs at least one value")
    values = [parse_value(t, where) for t in texts]
    return Axis(key, values, [yaml_text(v) for v in values])


def random_key(spec: str) -> tuple[str, Distribution]:
    """``--random KEY=DIST``."""
    where = f"--random {spec}"
    if "=" not in spec:
        raise CampaignError(f"{where}: expected KEY=DIST (uniform(a,b), normal(mu,sigma), choice(a,b,c))")
    key, _, text = spec.partition("=")
    return _check_key(key, where), parse_distribution(text, where)


# ============================================================================ the sweep file


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


class PlotFileSpec(_Strict):
    metric: str | Annotated[list[str], Field(min_length=1)] = "max_dtau"
    log_x: bool = False
    log_y: bool = False
    reference: float | None = None
    reference_label: str = ""


class SweepFile(_Strict):
    """A sweep file (``docs/campaigns.md``): the command line's options as YAML keys."""

    scenario: str  # a shipped scenario's name, or a path relative to the sweep file
    description: str = ""
    set: dict[str, Any] = {}
    grid: dict[str, Annotated[list[Any], Field(min_length=1)]] = {}
    random: dict[str, str] = {}
    seeds: Annotated[int, Field(ge=1)] | None = None
    random_seed: Annotated[int, Field(ge=0)] = 0
    plot: str | Annotated[list[str], Field(min_length=1)] | PlotFileSpec = "max_dtau"
    record: Literal[RECORD_MODES] = "failed"  # type: ignore[valid-type]
    workers: Annotated[int, Field(ge=1)] | None = None
    engine: Literal[ENGINES] = "processes"  # type: ignore[valid-type]


def is_sweep_file(path: Path) -> bool:
    """A YAML mapping with a ``scenario`` key and no ``tasks``: a sweep file, not a scenario."""
    if path.suffix not in (".yaml", ".yml") or not path.is_file():
        return False
    try:  # the scenarios' reader and guards (size, depth, aliases); its errors come later
        data, _ = _parse_yaml(read_input_text(path, "sweep file"), str(path))
    except (ScenarioError, OSError, ValueError):
        return False
    return isinstance(data, dict) and "scenario" in data and "tasks" not in data


def load_sweep_file(path: Path) -> Campaign:
    """Read and validate a sweep file; every problem is one ``file:line: key: reason``."""
    src = str(path)
    try:
        text = read_input_text(path, "sweep file")
    except (OSError, ValueError) as exc:
        raise CampaignError(str(exc) if str(exc).startswith(src) else f"{src}: {exc}") from None
    try:
        data, lines = _parse_yaml(text, src)
    except ScenarioError as exc:
        raise CampaignError(str(exc)) from None

    def line(p: tuple) -> int | None:
        while p and p not in lines:
            p = p[:-1]
        return lines.get(p)

    def fail(p: tuple, reason: str) -> CampaignError:
        ln = line(p)
        return CampaignError(": ".join(x for x in (f"{src}:{ln}" if ln else src, format_key(p), reason) if x))

    if not isinstance(data, dict):
        raise fail((), "a sweep file must be a YAML mapping (scenario, grid, random, seeds, ...)")
    try:
        sf = SweepFile.model_validate(data)
    except ValidationError as exc:
        # the most specific error (an untagged union reports one per member)
        e = max(exc.errors(), key=lambda err: len(err["loc"]))
        place = _locate(tuple(e["loc"]), SweepFile)
        raise fail(place.path, _reason(e, place)) from None
    scen = Path(sf.scenario)
    if scen.suffix in (".yaml", ".yml"):
        scen = scen if scen.is_absolute() else path.parent / scen
    else:
        scen = resolve_scenario(sf.scenario)
    if not scen.is_file():
        raise fail(("scenario",), f"no scenario {sf.scenario!r} (a shipped scenario's name or a "
                   "path relative to the sweep file)")
    if is_sweep_file(scen):
        raise fail(("scenario",), f"{scen} is itself a sweep file; 'scenario' names a scenario "
                   "file (one with tasks), and sweep files do not nest")
    camp = Campaign(scenario=scen, description=sf.description, seeds=sf.seeds,
                    random_seed=sf.random_seed, record=sf.record, workers=sf.workers,
                    engine=sf.engine, source=src)
    camp.sets = [f"{k}={yaml_text(v)}" for k, v in sf.set.items()]
    for k, vals in sf.grid.items():
        try:
            camp.grid.append(Axis(_check_key(k, "grid"), list(vals), [yaml_text(v) for v in vals]))
        except CampaignError as exc:
            raise fail(("grid", k), str(exc).partition(": ")[2]) from None
    for k, d in sf.random.items():
        try:
            camp.random.append((_check_key(k, "random"), parse_distribution(d, "random")))
        except CampaignError as exc:
            raise fail(("random", k), str(exc).partition(": ")[2]) from None
    if isinstance(sf.plot, (str, list)):
        camp.plot = PlotSpec([sf.plot] if isinstance(sf.plot, str) else list(sf.plot))
    else:
        metrics = [sf.plot.metric] if isinstance(sf.plot.metric, str) else list(sf.plot.metric)
        camp.plot = PlotSpec(metrics, sf.plot.log_x, sf.plot.log_y, sf.plot.reference,
                             sf.plot.reference_label)
    return camp


# ============================================================================ variants


@dataclass
class Variant:
    """One run of the campaign: its swept values, seed, overrides and validated scenario."""

    index: int
    id: str
    values: dict[str, Any]  # swept key -> value (grid values and random draws)
    seed: int | None  # the --seeds value (None without --seeds; see `plant_seed`)
    overrides: list[str]
    scenario: Scenario | None = None
    hash: str = ""

    @property
    def plant_seed(self) -> int:
        return self.scenario.plant.seed if self.scenario is not None else (self.seed or 0)

    def label(self) -> str:
        parts = [f"{k}={yaml_text(v)}" for k, v in self.values.items()]
        if self.seed is not None:
            parts.append(f"seed={self.seed}")
        return ", ".join(parts)


def draws(camp: Campaign, seed: int) -> dict[str, Any]:
    """The random keys' values for one seed: the same for every grid point (common random
    numbers), reproducible from ``(random_seed, seed)``."""
    rng = np.random.default_rng([camp.random_seed, seed])
    return {k: d.draw(rng) for k, d in camp.random}


def expand(camp: Campaign) -> list[Variant]:
    """Every variant, in order: grid points (the last --grid key fastest), then seeds."""
    n = math.prod(len(a.values) for a in camp.grid) * (camp.seeds or 1)
    if n > MAX_VARIANTS:  # said before a list of them is made (--seeds 100000000)
        sizes = " x ".join([f"{len(a.values)} ({a.key})" for a in camp.grid]
                           + ([f"{camp.seeds} (--seeds)"] if camp.seeds else []))
        raise CampaignError(f"{n} variants ({sizes}) are more than one campaign runs "
                            f"(at most {MAX_VARIANTS}: each is validated before anything runs, "
                            "and each is a run of its own); split it into several campaigns")
    points = list(itertools.product(*[list(zip(a.values, a.texts)) for a in camp.grid]))
    seeds: list[int | None] = list(range(camp.seeds)) if camp.seeds is not None else [None]
    width = max(3, len(str(n - 1)))
    out = []
    for point in points:
        for s in seeds:
            values: dict[str, Any] = {}
            overrides = list(camp.sets)
            for axis, (v, t) in zip(camp.grid, point):
                values[axis.key] = v
                overrides.append(f"{axis.key}={t}")
            if s is not None:
                overrides.append(f"{SEED_KEY}={s}")
            for k, v in draws(camp, s if s is not None else 0).items():
                values[k] = v
                overrides.append(f"{k}={yaml_text(v)}")
            i = len(out)
            out.append(Variant(i, f"v{i:0{width}d}", values, s, overrides))
    return out


def scenario_hash(sc: Scenario) -> str:
    """What makes a result reusable: the validated scenario (all keys, defaults filled in) and
    the bytes of its model file."""
    h = hashlib.sha256()
    h.update(json.dumps(sc.model_dump(mode="json", by_alias=True), sort_keys=True).encode())
    try:
        h.update(Path(sc.model_path).read_bytes())
    except OSError:
        h.update(str(sc.model_path).encode())
    return h.hexdigest()[:16]


def validate(camp: Campaign, variants: list[Variant], progress=None) -> None:
    """Load every variant as a scenario; the first that does not validate is a CampaignError
    naming the variant, the key and the reason. ``progress(k, n)`` is called before each."""
    for k, v in enumerate(variants):
        if progress is not None:
            progress(k, len(variants))
        try:
            v.scenario = load_scenario(camp.scenario, v.overrides)
        except ScenarioError as exc:
            where = f"{exc.path}:{exc.line}" if exc.line else exc.path
            from_override = f" (from --set {exc.override})" if exc.override in camp.sets else ""
            raise CampaignError(f"variant {v.id} ({v.label() or 'no swept keys'}): {where}: "
                                f"{exc.key or 'scenario'}: {exc.reason}{from_override}") from None
        v.hash = scenario_hash(v.scenario)
