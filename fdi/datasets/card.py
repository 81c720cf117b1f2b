"""The dataset card: ``DIR/README.md``, what was run, how to load it, counts per fault class."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pandas as pd

from fdi._output import write_text

__all__ = ["CAMPAIGN_INFO", "write_card"]

#: File the campaign runner leaves beside the manifest: its spec, hash and provenance.
CAMPAIGN_INFO = "campaign.json"


def _table(df: pd.DataFrame, by: list[str]) -> str:
    if df.empty:
        return "(no runs)\n"
    counts = df.groupby(by, dropna=False).size().reset_index(name="runs")
    status = df.pivot_table(
        index=by, columns="status", values="run_id", aggfunc="count", fill_value=0, dropna=False
    )
    header = "| " + " | ".join(by + ["runs"] + [str(c) for c in status.columns]) + " |\n"
    header += "|" + "---|" * (len(by) + 1 + len(status.columns)) + "\n"
    lines = []
    for _, row in counts.iterrows():
        key = tuple(row[c] for c in by)
        s = status.loc[key if len(by) > 1 else key[0]]
        cells = ["—" if pd.isna(v) else str(v) for v in key]
        cells += [str(int(row["runs"]))] + [str(int(v)) for v in s]
        lines.append("| " + " | ".join(cells) + " |\n")
    return header + "".join(lines)


def write_card(root: str | os.PathLike[str], df: pd.DataFrame) -> Path:
    """Write ``<root>/README.md`` describing the dataset in ``df`` (its manifest).

    Reads the campaign's spec and provenance from ``<root>/campaign.json`` when present.
    """
    root = Path(root)
    info: dict[str, Any] = {}
    if (root / CAMPAIGN_INFO).is_file():
        try:
            info = json.loads((root / CAMPAIGN_INFO).read_text())
        except ValueError:
            info = {}
    spec = info.get("spec", {})
    name = spec.get("name") or (str(df["campaign"].iloc[0]) if len(df) else root.name)
    n = len(df)
    status = df["status"].value_counts().to_dict() if n else {}
    steps = int(df["n_steps"].fillna(0).sum()) if n else 0
    size = int(df["size_bytes"].fillna(0).sum()) if n else 0
    lines = [
        f"# Dataset {name}\n\n",
        f"{spec.get('description', '')}\n\n" if spec.get("description") else "",
        "Fault-injection campaign made with pin-fdi: closed-loop runs of a robot arm "
        "with faults injected, each logged to an MCAP file.\n\n",
        "## What was run\n\n",
        f"- runs: {n} ({', '.join(f'{v} {k}' for k, v in sorted(status.items())) or 'none'})\n",
        f"- simulated: {steps} control steps, {df['duration_s'].fillna(0).sum():.0f} s\n"
        if n
        else "",
        f"- on disk: {size / 1e6:.1f} MB of run logs\n",
        f"- robots: {', '.join(sorted(df['robot'].dropna().unique()))}\n" if n else "",
        f"- controllers: {', '.join(sorted(df['controller'].dropna().unique()))}\n" if n else "",
        f"- base scenario: `{spec.get('scenario', '?')}`; "
        f"spec hash `{info.get('spec_hash', '?')}`\n",
        f"- pin-fdi {info.get('package_version', '?')}, git revision "
        f"`{info.get('git_revision', '?')}`\n",
    ]
    if spec:
        lines += [
            "\nThe campaign spec (`campaign.toml` beside this file is the file as given):\n\n",
            "```json\n",
            json.dumps(spec, indent=2, sort_keys=True),
            "\n```\n",
        ]
    lines += [
        "\n## Counts per fault class\n\n",
        _table(df.assign(fault_class=df["fault_class"].fillna("healthy")), ["fault_class"]),
        "\n## Counts per fault type and split\n\n",
        _table(df, ["label", "split"]),
        "\n## Layout\n\n",
        "```\n",
        "runs/<run id>.mcap        one run log each (Foxglove opens them)\n",
        "runs/<run id>.failed.json a run that raised: its error\n",
        "manifest.parquet          one row per run (rebuild: fdi dataset index DIR)\n",
        "campaign.toml, campaign.json   the spec and its provenance\n",
        "fits/<fingerprint>.json   what the diagnosis ran on (fdi.load_fitted reads it)\n",
        "```\n\n",
        "## How to load it\n\n",
        "```python\n",
        "import fdi.datasets\n\n",
        "# from the folder that holds this one, or from anywhere with FDI_DATASETS set to it\n",
        f'ds = fdi.datasets.open("{root.name}")\n',
        "ds.manifest                                  # pandas DataFrame, one row per run\n",
        'test = ds.filter(split="test", status="ok")  # filter by manifest columns\n',
        "run = test.load(test.run_ids[0])             # the same Run fdi.load_run returns\n",
        'tau = test.series("tau_cmd")                 # {run id: (n, nv) array}, decoded in bulk\n',
        "```\n",
    ]
    return write_text(root / "README.md", "".join(lines))
