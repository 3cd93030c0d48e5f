"""Parameter studies: a base case, the keys to vary, one HDF5 file per scenario, a summary.

Sweep file (TOML)::

    base = "en50318_250.toml"          # a run file (relative to the sweep file, or bundled)
    mode = "grid"                      # every combination; "list": the [[scenarios]] tables
    output_dir = "sweep_speed"         # relative to the working directory
    [parameters]                       # any configuration key (see taichi_ocl.variants)
    "run.train.speed_km_h" = [200.0, 250.0, 300.0]
    "pantographs[0].static_force_N" = [100.0, 120.0]

Scenarios run on Dask distributed: a local cluster on this machine's cores by default, or an
existing scheduler. A scenario whose file is complete and records the same configuration is
not run again, so a stopped sweep restarts where it was.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .config import ConfigError, _read_toml, _resolve, load_case

log = logging.getLogger(__name__)

QUANTITIES = ("mean_N", "std_N", "mean_plus_3std_N", "mean_minus_3std_N", "max_N", "min_N",
              "contact_loss_percent", "max_uplift_at_supports_mm", "target_mean_N")


@dataclass(frozen=True)
class Sweep:
    base: Path  #: the base run file
    scenarios: tuple[dict[str, Any], ...]  #: the changed keys of each scenario
    keys: tuple[str, ...]  #: the swept keys, in order
    output_dir: Path


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file; every scenario is validated as a case."""
    path = Path(path)
    data = _read_toml(path)
    allowed = {"base", "mode", "output_dir", "parameters", "scenarios"}
    for key in data:
        if key not in allowed:
            raise ConfigError(f"{path}: unknown key '{key}'; valid keys: {', '.join(sorted(allowed))}")
    if "base" not in data:
        raise ConfigError(f"{path}: missing key 'base': the run file the sweep varies")
    mode = data.get("mode", "grid")
    if mode not in ("grid", "list"):
        raise ConfigError(f"{path}: key 'mode' = {mode!r}: expected 'grid' or 'list'")
    base = _resolve(data["base"], path.parent)
    if mode == "grid":
        params = data.get("parameters")
        if not isinstance(params, dict) or not params:
            raise ConfigError(f"{path}: key 'parameters': expected a table of key = [values]")
        for k, v in params.items():
            if not isinstance(v, list) or not v:
                raise ConfigError(f"{path}: key 'parameters.{k}' = {v!r}: expected a non-empty "
                                  "list of values")
        keys = tuple(params)
        scenarios = tuple(dict(zip(keys, combo, strict=True))
                          for combo in itertools.product(*params.values()))
    else:
        listed = data.get("scenarios")
        if not isinstance(listed, list) or not listed or not all(isinstance(s, dict)
                                                                  for s in listed):
            raise ConfigError(f"{path}: key 'scenarios': expected [[scenarios]] tables")
        keys = tuple(dict.fromkeys(k for s in listed for k in s))
        scenarios = tuple(dict(s) for s in listed)
    out = Path(data.get("output_dir", path.stem))  # outputs go where the user works
    sweep = Sweep(base, scenarios, keys, out)
    case = load_case(base)
    from .variants import with_values
    for i, s in enumerate(scenarios):
        try:
            with_values(case, s, label=f"scenario {i}")
        except ConfigError as exc:
            raise ConfigError(f"{path}: scenario {i} {s}: {exc}") from None
    return sweep


def scenario_id(changes: dict[str, Any]) -> str:
    text = json.dumps(changes, sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:10]


def _finished(path: Path, config_json: str) -> bool:
    import h5py

    if not path.exists():
        return False
    try:
        with h5py.File(path, "r") as f:
            return bool(f.attrs.get("complete")) and f.attrs.get("configuration") == config_json
    except OSError:
        return False


def run_scenario(base: str, changes: dict[str, Any], out: str) -> dict:
    """Run one scenario (on a worker); returns its summary row. Skips a finished file."""
    import h5py

    from .output import _json_default
    from .simulate import simulate
    from .variants import with_values

    case = with_values(load_case(base), changes, label=json.dumps(changes, default=str))
    config_json = json.dumps(case.to_dict(), default=_json_default)
    path = Path(out)
    skipped = _finished(path, config_json)
    if not skipped:
        simulate(case, output=path)
    row: dict[str, Any] = {"scenario": path.stem, "file": path.name, "skipped": skipped}
    row.update({k: v for k, v in changes.items()})
    with h5py.File(path, "r") as f:
        for p in range(len(case.pantographs)):
            attrs = dict(f[f"pantographs/statistics/{p}"].attrs)
            for q in QUANTITIES:
                row[f"p{p}_{q}"] = float(attrs[q])
    return row


def run_sweep(sweep: Sweep, scheduler: str | None = None, n_workers: int | None = None) -> list[dict]:
    """Run every scenario on Dask; write summary.csv, summary.h5 and plots; return the rows."""
    from dask.distributed import Client, LocalCluster

    sweep.output_dir.mkdir(parents=True, exist_ok=True)
    cluster = None
    if scheduler is None:
        import os
        cluster = LocalCluster(n_workers=n_workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        futures = [client.submit(run_scenario, str(sweep.base), s,
                                 str(sweep.output_dir / f"scenario_{scenario_id(s)}.h5"),
                                 pure=False) for s in sweep.scenarios]
        rows = client.gather(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    write_summary(sweep, rows)
    return rows


def write_summary(sweep: Sweep, rows: list[dict]) -> None:
    import h5py

    columns = list(dict.fromkeys(k for r in rows for k in r))
    with open(sweep.output_dir / "summary.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)
    with h5py.File(sweep.output_dir / "summary.h5", "w") as f:
        for c in columns:
            vals = [r.get(c) for r in rows]
            if all(isinstance(v, (int, float, bool, np.floating)) for v in vals):
                f[c] = np.array(vals, dtype=float)
            else:
                f[c] = np.array([str(v) for v in vals], dtype=h5py.string_dtype())
        f.attrs["base"] = str(sweep.base)
        f.attrs["keys"] = json.dumps(list(sweep.keys))
    _plots(sweep, rows)


def _plots(sweep: Sweep, rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    numeric = [k for k in sweep.keys if all(isinstance(r[k], (int, float)) for r in rows)]
    if not numeric:
        return
    x_key, others = numeric[0], [k for k in sweep.keys if k != numeric[0]]
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in others), []).append(r)
    pantos = sorted({int(c.split("_")[0][1:]) for r in rows for c in r if c.startswith("p")
                     and c.split("_")[0][1:].isdigit()})
    fig, axes = plt.subplots(3, 3, figsize=(12, 10))
    for ax, q in zip(axes.ravel(), QUANTITIES, strict=True):
        for g, members in groups.items():
            members = sorted(members, key=lambda r: r[x_key])
            for p in pantos:
                label = ", ".join(f"{k}={v}" for k, v in zip(others, g, strict=True))
                ax.plot([m[x_key] for m in members], [m[f"p{p}_{q}"] for m in members], "o-",
                        label=f"p{p} {label}".strip())
        ax.set(xlabel=x_key, title=q)
    axes.ravel()[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(sweep.output_dir / "summary.png", dpi=100)
    plt.close(fig)


